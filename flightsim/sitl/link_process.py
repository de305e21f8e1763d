"""The physics process's end of the SITL's link process (link.py): it starts the process and
speaks to it, in link_records.py's records."""

from __future__ import annotations

import socket
import subprocess
import sys
from collections import deque
from pathlib import Path
from select import select

from flightsim.sitl.link_records import Outgoing, Records, record
from mav_common.errors import UserError

# Wall time the physics process gives the link process to start (its imports, on a busy
# machine), and to flush its logs and stop and exit, before it is killed.
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


class LinkProcess:
    """Starts the link process for ``vehicles`` vehicles and speaks to it; UserError if it
    cannot serve them (a port in use) or once it has ended."""

    def __init__(
        self, vehicles: int, tlog_dir: Path | None, epoch_us: int, instance: int = 0
    ) -> None:
        ours, theirs = socket.socketpair()
        command = [
            sys.executable,
            "-m",
            "flightsim.sitl.link",
            "--channel-fd",
            str(theirs.fileno()),
        ]
        command += ["--vehicles", str(vehicles), "--instance", str(instance)]
        command += ["--epoch-us", str(epoch_us)]
        if tlog_dir is not None:
            command += ["--tlog", str(tlog_dir)]
        # Its own session: a Ctrl-C at the terminal reaches the physics process only, which
        # then stops the link in order.
        self.proc = subprocess.Popen(command, pass_fds=(theirs.fileno(),), start_new_session=True)
        theirs.close()
        self._sock = ours
        self._records = Records()
        self._inbox: deque = deque()
        try:
            first = self._next(START_TIMEOUT_S)
        except UserError:
            self._close()
            raise
        if first is None or first[0] != "ready":
            self.proc.kill()
            self._close()
            raise UserError(
                first[1]
                if first is not None
                else f"the SITL's link process did not start within {START_TIMEOUT_S:g} s"
            )

    def send(self, outgoing: list[Outgoing]) -> None:
        """Hand over messages to pack and send, in order."""
        try:
            self._sock.sendall(record(("send", outgoing)))
        except OSError:
            raise UserError(self._ended()) from None

    def receive(self, timeout_s: float) -> tuple | None:
        """What one client did, waiting at most ``timeout_s`` of wall time; None if nothing
        came. Either ``("heard", vehicle index, client id, [Heard, ...])``, or ``("joined",
        ...)`` or ``("gone", ...)`` with the vehicle index and client id."""
        rec = self._next(timeout_s)
        if rec is not None and rec[0] not in ("heard", "joined", "gone"):
            raise UserError(f"the SITL's link process said {rec[0]!r} unasked")
        return rec

    def stop(self) -> list[dict[str, int]] | None:
        """Stop the link process; its send errors per vehicle, or None if it had ended or
        did not answer within STOP_TIMEOUT_S (it is killed then)."""
        errors = None
        try:
            self._sock.sendall(record(("stop",)))
            # Frames heard after the last turn are passed over: the flight is over.
            while (rec := self._next(STOP_TIMEOUT_S)) is not None and rec[0] != "stopped":
                pass
            if rec is not None:
                errors = rec[1]
        except (OSError, UserError):
            pass
        self._close()
        return errors

    def _next(self, timeout_s: float) -> tuple | None:
        """The next record, waiting at most ``timeout_s``; None if none came in time.
        UserError once the link process has ended."""
        while not self._inbox:
            if not select([self._sock], [], [], timeout_s)[0]:
                return None
            try:
                data = self._sock.recv(65536)
            except OSError:
                data = b""
            if not data:
                raise UserError(self._ended())
            self._inbox.extend(self._records.feed(data))
        return self._inbox.popleft()

    def _ended(self) -> str:
        code = self._wait()
        return (
            f"the SITL's link process (its sockets and tlogs) ended with exit code {code}; "
            "the vehicles cannot be served without it"
        )

    def _wait(self) -> int:
        """The link process's exit code, killing it if it has not exited in STOP_TIMEOUT_S."""
        try:
            return self.proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()

    def _close(self) -> None:
        self._sock.close()
        self._wait()
