"""Start and stop the real processes of the stack for the integration tests."""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

SPEEDUP = 20.0


class Proc:
    """A child process whose output lines are collected as they come."""

    def __init__(self, args: list[str], ready_prefix: str | None = None) -> None:
        self.args = args
        self.proc = subprocess.Popen(
            [sys.executable, "-m", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if ready_prefix is not None:
            self.expect(ready_prefix, 30.0)

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)
            self._queue.put(line)

    def expect(self, prefix: str, wall_timeout_s: float) -> str:
        """Wait for an output line starting with ``prefix``."""
        end = time.monotonic() + wall_timeout_s
        while time.monotonic() < end:
            try:
                line = self._queue.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None and self._queue.empty():
                    break
                continue
            if line.startswith(prefix):
                return line
        raise AssertionError(
            f"{self.args[0]} never printed {prefix!r}; output:\n{''.join(self.lines)}"
            f"\nstderr:\n{self.proc.stderr.read() if self.proc.poll() is not None else ''}"
        )

    def wait(self, wall_timeout_s: float) -> int:
        return self.proc.wait(timeout=wall_timeout_s)

    def stop(self, sig: int = signal.SIGINT) -> tuple[int, str, str]:
        """Signal the process, wait for it, and return (exit code, stdout, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        err = self.proc.stderr.read()
        self._reader.join(timeout=5)  # the last lines
        return self.proc.returncode, "".join(self.lines), err

    @property
    def banner(self) -> list[str]:
        return self.lines


class SitlProcess(Proc):
    def __init__(self, workdir: Path, *extra: str, speedup: float = SPEEDUP) -> None:
        self.tlog_dir = workdir / "tlogs"
        self.truth_log = workdir / "truth.csv"
        super().__init__(
            [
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
            ready_prefix="running at",
        )


def slave(workdir: Path, key_file: Path) -> Proc:
    return Proc(
        [
            "mav_slave.cli",
            "--key-file",
            str(key_file),
            "--tlog",
            str(workdir / "tlogs"),
            "--stats",
            str(workdir / "slave.json"),
        ],
        ready_prefix="mav-slave: relaying",
    )


def master_fly(workdir: Path, key_file: Path, *extra: str) -> Proc:
    return Proc(
        [
            "mav_master.cli",
            "fly",
            "--policy",
            "scripted",
            "--key-file",
            str(key_file),
            "--tlog",
            str(workdir / "tlogs"),
            "--stats",
            str(workdir / "master.json"),
            *extra,
        ]
    )


def make_key(workdir: Path) -> Path:
    key = workdir / "radio.key"
    key.write_text("00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n")
    key.chmod(0o600)
    return key
