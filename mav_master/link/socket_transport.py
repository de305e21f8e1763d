"""The live transport: the master's own autopilot link, and the signed radio link to the slave.

Both directions of the radio link are signed: what arrives on it unsigned, signed with
another key or replayed is dropped and counted by reason in ``dropped``, as the slave does.

The own autopilot's TIMESYNC requests are answered at the next ``receive``, once the mission
has acted on what came with them: a SITL that keeps the master's pace (flightsim/sitl/pacing.py)
then waits for its decisions and setpoints, not only for its reading.
"""

from __future__ import annotations

import select
import time
from collections import Counter

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.cpu import CpuAccount
from mav_common.protocol import read_in_turn, timesync_answer
from mav_common.signed_link import refusal
from mav_common.tlog import TlogWriter
from mav_master.link.pair_link import MissionError

OWN_LINK_WALL_TIMEOUT_S = 5.0  # the own autopilot silent this long (wall) is lost: no sim clock


class SocketTransport:
    """A ``Transport`` over two pymavlink connections; every frame in and out is logged."""

    def __init__(
        self,
        own: mavutil.mavfile,
        radio: mavutil.mavfile,
        master_sysid: int,
        slave_sysid: int,
        key: bytes,
        tlogs: dict[str, TlogWriter] | None = None,
        cpu: CpuAccount | None = None,
    ) -> None:
        self.own = own
        self.radio = radio
        self.master_sysid = master_sysid
        self.slave_sysid = slave_sysid
        radio.setup_signing(key, sign_outgoing=True)
        self.key = key
        self.cpu = cpu or CpuAccount()
        # pymavlink checks each signature while it parses: counted on its own.
        radio.mav.check_signature = self.cpu.timed("signature checks", radio.mav.check_signature)
        self.dropped: Counter[str] = Counter()
        self.tlogs = tlogs or {}
        self._own_heard_wall = time.monotonic()
        self._answers: list[mavlink.MAVLink_message] = []  # TIMESYNC answers, sent next receive

    def receive(self, wait_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        out = []
        readers = (
            self.cpu.timed("parse autopilot", self.own.recv_msg),
            self.cpu.timed("parse radio", self.radio.recv_msg),
        )
        answers, self._answers = self._answers, []
        for answer in answers:
            self.send(self.master_sysid, answer)
        try:
            select.select([self.own.fd, self.radio.fd], [], [], wait_s)
            for index, msg in read_in_turn(readers):
                if index == 0:
                    self._log("autopilot", msg)
                    self._own_heard_wall = time.monotonic()
                    answer = timesync_answer(msg)
                    if answer is not None:
                        self._answers.append(answer)
                    out.append((self.master_sysid, msg))
                elif msg.get_type() == "BAD_DATA":
                    self.dropped[refusal(msg, self.key)] += 1
                else:
                    self._log("radio", msg)
                    out.append((self.slave_sysid, msg))
        except OSError as exc:
            raise MissionError(f"a link failed: {exc.strerror or exc}") from None
        if time.monotonic() - self._own_heard_wall > OWN_LINK_WALL_TIMEOUT_S:
            raise MissionError("own autopilot silent: its link is lost")
        return out

    def send(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        own = sysid == self.master_sysid
        conn, name = (self.own, "autopilot") if own else (self.radio, "radio")
        try:
            conn.mav.send(msg)
        except OSError as exc:
            raise MissionError(f"cannot send on the {name} link: {exc.strerror or exc}") from None
        self._log(name, msg)

    def _log(self, link: str, msg: mavlink.MAVLink_message) -> None:
        tlog = self.tlogs.get(link)
        if tlog is not None and msg.get_type() != "BAD_DATA":
            with self.cpu.part("tlog"):
                tlog.write(bytes(msg.get_msgbuf()))
