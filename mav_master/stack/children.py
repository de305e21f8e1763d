"""The session's child processes: each one's output collected as it comes, and stopped in turn."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from mav_common.errors import UserError

STOP_WAIT_S = 20.0  # wall seconds a child gets to stop after SIGINT before it is killed


@dataclass
class Child:
    """One process of the stack, its output (stdout and stderr together) collected as it comes
    and copied into a log file."""

    name: str
    proc: subprocess.Popen
    output: list[str]
    _lines: queue.Queue[str]

    @classmethod
    def start(cls, name: str, module: str, args: list[str], log: Path | None = None) -> Child:
        """The Python module ``module`` of this interpreter, with ``args``."""
        return cls.run(name, [sys.executable, "-u", "-m", module, *args], log)

    @classmethod
    def run(
        cls, name: str, argv: list[str], log: Path | None = None, cwd: Path | None = None
    ) -> Child:
        """Any program, ``argv``, in ``cwd``."""
        try:
            proc = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd
            )
        except OSError as exc:
            raise UserError(f"cannot start {name} ({argv[0]}): {exc.strerror}") from None
        child = cls(name, proc, [], queue.Queue())

        def pump() -> None:
            with open(log or os.devnull, "w") as fh:
                for line in proc.stdout:
                    fh.write(line)
                    fh.flush()
                    child.output.append(line)
                    child._lines.put(line.rstrip("\n"))

        threading.Thread(target=pump, daemon=True).start()
        return child

    @property
    def text(self) -> str:
        return "".join(self.output)

    def next_line(self, timeout_s: float) -> str | None:
        """The next line of output, or None if none came within ``timeout_s`` (wall)."""
        try:
            return self._lines.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def wait_for(self, prefix: str, timeout_s: float) -> str:
        """The first new line that starts with ``prefix``; UserError if the process exits or
        ``timeout_s`` (wall) passes first."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            line = self.next_line(0.1)
            if line is not None and line.startswith(prefix):
                return line
            if line is None and self.finished:
                last = self.output[-1].strip() if self.output else "no output"
                raise UserError(f"{self.name} exited ({self.proc.returncode}): {last}")
        raise UserError(f"{self.name} printed no {prefix!r} within {timeout_s:g} s")

    @property
    def finished(self) -> bool:
        """The process has exited and every line of its output has been read."""
        return self.proc.poll() is not None and self._lines.empty()

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout_s)

    def stop(self, sig: int = signal.SIGINT) -> int:
        """Signal the process (if it still runs), wait for it, kill it if it will not stop."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode
