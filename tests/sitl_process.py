"""Start and stop a real ``flightsim sitl`` process for the integration tests."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

SPEEDUP = 20.0


class SitlProcess:
    def __init__(self, workdir: Path, *extra: str, speedup: float = SPEEDUP) -> None:
        self.tlog_dir = workdir / "tlogs"
        self.truth_log = workdir / "truth.csv"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "flightsim.cli",
                "sitl",
                "--speedup",
                str(speedup),
                "--tlog",
                str(self.tlog_dir),
                "--truth-log",
                str(self.truth_log),
                *extra,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.banner: list[str] = []
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.banner.append(line)
            if line.startswith("running at"):
                break
        else:
            raise AssertionError(f"sitl did not start: {self.proc.stderr.read()}")

    def stop(self, sig: int = signal.SIGINT) -> tuple[int, str, str]:
        """Signal the process, wait for it, and return (exit code, stdout, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        out, err = self.proc.communicate(timeout=30)
        return self.proc.returncode, "".join(self.banner) + out, err
