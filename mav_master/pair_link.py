"""What the master knows of both drones, whatever carries their messages.

``PairLink`` reads a ``Transport``, feeds each drone's estimator, keeps the simulated clock (the
master's own autopilot's time_boot_ms), and sends commands to either drone, waiting for their
COMMAND_ACK. A live flight's transport is the two sockets of ``SocketTransport``; training's
is the in-process ``SimBus``. The mission above it is the same for both.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.cpu import CpuAccount
from mav_common.errors import UserError
from mav_common.geo import GeoOrigin
from mav_common.protocol import AUTOPILOT_COMPID, command_long, home_of
from mav_master.config import MasterConfig
from mav_master.estimator import FAST_STREAMS, DroneEstimator

POLL_S = 0.02  # the longest wait for input: wall time live, simulated time in-process
ACK_TIMEOUT_S = 5.0  # simulated seconds for every addressed drone to acknowledge a command
ACK_RETRY_S = 0.25  # an unanswered command is sent again this often (simulated), until then


class MissionError(UserError):
    """The mission cannot go on: a command was refused, or a link went quiet."""


class Transport(Protocol):
    dropped: Counter[str]  # frames refused on the radio link, by reason

    def receive(self, wait_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        """What arrived within ``wait_s``, each message with the sysid of the drone whose link
        carried it. Raises MissionError when a link fails."""

    def send(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        """Send ``msg`` on drone ``sysid``'s link. Raises MissionError when it cannot."""


class PairLink:
    def __init__(
        self, config: MasterConfig, transport: Transport, cpu: CpuAccount | None = None
    ) -> None:
        self.config = config
        self.transport = transport
        self.cpu = cpu or CpuAccount()  # where the master's CPU goes (its --stats)
        self.master_sysid = config.link.sysid
        self.slave_sysid = config.link.slave_sysid
        self.time_s = 0.0
        self.first_time_s: float | None = None  # the clock's first reading
        self.clock_known = False
        self.last_seen_s: dict[int, float] = {}
        self.homes: dict[int, tuple[float, float, float]] = {}
        self.gps_fix: dict[int, int] = {}
        self.armed: dict[int, bool] = {}
        self.modes: dict[int, int] = {}  # each drone's Copter mode, from its heartbeat
        self.estimators: dict[int, DroneEstimator] = {}
        self.origin: GeoOrigin | None = None
        self._acks: dict[tuple[int, int], int] = {}
        self._next_heartbeat_s = 0.0

    # --- reading ----------------------------------------------------------------------------

    def poll(self, wait_s: float = POLL_S) -> None:
        with self.cpu.part("receive"):
            received = self.transport.receive(wait_s)
        for link_sysid, msg in received:
            self._handle(msg, link_sysid)
        if self.time_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = self.time_s + 1.0 / self.config.link.heartbeat_hz
            self.send(
                self.slave_sysid,
                mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink.MAV_STATE_ACTIVE,
                    3,
                ),
            )

    def _handle(self, msg: mavlink.MAVLink_message, link_sysid: int) -> None:
        """Only a drone's own autopilot, on that drone's link, is believed."""
        sysid = msg.get_srcSystem()
        if msg.get_type() == "BAD_DATA" or sysid != link_sysid:
            return
        if msg.get_srcComponent() != AUTOPILOT_COMPID:
            return
        kind = msg.get_type()
        if sysid == self.master_sysid and hasattr(msg, "time_boot_ms"):
            self.time_s = msg.time_boot_ms / 1000.0
            if not self.clock_known:
                self.first_time_s, self.clock_known = self.time_s, True
        self.last_seen_s[sysid] = self.time_s
        if kind == "COMMAND_ACK":
            self._acks[(sysid, msg.command)] = msg.result
        elif kind == "HEARTBEAT":
            self.armed[sysid] = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.modes[sysid] = msg.custom_mode
        elif kind == "HOME_POSITION":
            self.homes[sysid] = home_of(msg)
        elif kind == "GPS_RAW_INT":
            self.gps_fix[sysid] = msg.fix_type
        estimator = self.estimators.get(sysid)
        if estimator is not None:
            with self.cpu.part(f"ekf drone {sysid}"):
                estimator.feed(msg)

    def start_estimators(self) -> None:
        """Home is the midpoint of the two drones' homes; both estimators work from it, on the
        IMU stream the mission asked for."""
        self.origin = GeoOrigin.midpoint(
            [self.homes[self.master_sysid], self.homes[self.slave_sysid]]
        )
        imu = mavlink.mavlink_map[FAST_STREAMS[0]].msgname
        for sysid in (self.master_sysid, self.slave_sysid):
            self.estimators[sysid] = DroneEstimator(self.config.estimator, self.origin, imu)

    # --- waiting ----------------------------------------------------------------------------

    def wait_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Poll until ``done()``; raise MissionError after ``timeout_s`` of simulated time."""
        while not self.clock_known:  # the clock is the own autopilot's, once it has spoken
            self.poll()
        start = self.time_s
        while not done():
            self.poll()
            if self.time_s - start > timeout_s:
                raise MissionError(f"timed out after {timeout_s:g} s (sim) waiting for {what}")

    def sleep(self, seconds: float) -> None:
        """Keep polling for ``seconds`` of simulated time."""
        until = self.time_s + seconds
        self.wait_until(lambda: self.time_s >= until, seconds + 5.0, "time to pass")

    def stale(self) -> list[int]:
        """Drones whose telemetry is older than the mission's ``stale_s``."""
        limit = self.config.mission.stale_s
        return [
            sysid
            for sysid in (self.master_sysid, self.slave_sysid)
            if self.time_s - self.last_seen_s.get(sysid, -math.inf) > limit
        ]

    # --- sending ----------------------------------------------------------------------------

    def send(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        with self.cpu.part("sign and send"):
            self.transport.send(sysid, msg)

    def command(
        self,
        sysids: tuple[int, ...],
        command: int,
        *params: float,
        done_already: Callable[[int], bool] = lambda sysid: False,
    ) -> None:
        """COMMAND_LONG to each drone at once; wait for every ACK and require ACCEPTED.

        A drone that has not answered is sent the command again every ACK_RETRY_S, so that a
        lossy link costs time, not the mission. Since the first ACCEPTED may be the one lost,
        a refusal of a re-sent command counts as done when ``done_already(sysid)`` says the
        first one took effect (a take-off that is already climbing, say)."""
        for sysid in sysids:
            self._acks.pop((sysid, command), None)
        sent = 0
        next_send_s = -math.inf

        def answered() -> bool:
            nonlocal sent, next_send_s
            waiting = [s for s in sysids if (s, command) not in self._acks]
            if waiting and self.time_s >= next_send_s:
                for sysid in waiting:
                    self.send(sysid, command_long(sysid, command, *params, confirmation=sent))
                sent += 1
                next_send_s = self.time_s + ACK_RETRY_S
            return not waiting

        name = mavlink.enums["MAV_CMD"][command].name
        self.wait_until(answered, ACK_TIMEOUT_S, f"{name} acknowledged")
        refused = {
            s: self._acks[(s, command)]
            for s in sysids
            if self._acks[(s, command)] != 0 and not (sent > 1 and done_already(s))
        }
        if refused:
            results = ", ".join(
                f"drone {s}: {mavlink.enums['MAV_RESULT'][r].name}" for s, r in refused.items()
            )
            raise MissionError(f"{name} refused ({results})")
