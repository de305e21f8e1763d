"""The master's two links: its own autopilot, and the signed radio link to the slave.

It reads both, feeds each drone's estimator, keeps the simulated clock (the master's own
autopilot's time_boot_ms), and sends commands to either drone, waiting for their COMMAND_ACK.
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.errors import FlightsimError
from flightsim.geo import GeoOrigin
from flightsim.tlog import TlogWriter
from mav_master.config import MasterConfig
from mav_master.estimator import DroneEstimator

AUTOPILOT_COMPID = 1
POLL_S = 0.02  # wall-clock wait for input
OWN_LINK_WALL_TIMEOUT_S = 5.0  # the own autopilot silent this long (wall) is lost: no sim clock


class MissionError(FlightsimError):
    """The mission cannot go on: a command was refused, or a link went quiet."""


class PairLink:
    def __init__(
        self,
        config: MasterConfig,
        own: mavutil.mavfile,
        radio: mavutil.mavfile,
        key: bytes,
        tlogs: dict[str, TlogWriter] | None = None,
    ) -> None:
        self.config = config
        self.own = own
        self.radio = radio
        radio.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=_telemetry_ok)
        self.tlogs = tlogs or {}
        self.master_sysid = config.link.sysid
        self.slave_sysid = config.link.slave_sysid
        self.time_s = 0.0
        self.clock_known = False
        self.last_seen_s: dict[int, float] = {}
        self._own_heard_wall = time.monotonic()
        self.homes: dict[int, tuple[float, float, float]] = {}
        self.gps_fix: dict[int, int] = {}
        self.armed: dict[int, bool] = {}
        self.relative_alt_m: dict[int, float] = {}
        self.estimators: dict[int, DroneEstimator] = {}
        self.origin: GeoOrigin | None = None
        self._acks: dict[tuple[int, int], int] = {}
        self._next_heartbeat_s = 0.0
        self.ekf_cpu_s = 0.0
        self.ekf_messages = 0
        self.on_message: Callable[[mavlink.MAVLink_message], None] = lambda msg: None

    # --- reading ----------------------------------------------------------------------------

    def poll(self, wait_s: float = POLL_S) -> None:
        try:
            select.select([self.own.fd, self.radio.fd], [], [], wait_s)
            while (msg := self.own.recv_msg()) is not None:
                self._log("autopilot", msg)
                self._own_heard_wall = time.monotonic()
                self._handle(msg, self.master_sysid)
            while (msg := self.radio.recv_msg()) is not None:
                self._log("radio", msg)
                self._handle(msg, self.slave_sysid)
        except OSError as exc:
            raise MissionError(f"a link failed: {exc.strerror or exc}") from None
        if time.monotonic() - self._own_heard_wall > OWN_LINK_WALL_TIMEOUT_S:
            raise MissionError("own autopilot silent: its link is lost")
        if self.time_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = self.time_s + 1.0 / self.config.link.heartbeat_hz
            self.send_radio(
                mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
                )
            )

    def _log(self, link: str, msg: mavlink.MAVLink_message) -> None:
        tlog = self.tlogs.get(link)
        if tlog is not None and msg.get_type() != "BAD_DATA":
            tlog.write(bytes(msg.get_msgbuf()))

    def _handle(self, msg: mavlink.MAVLink_message, expected_sysid: int) -> None:
        sysid = msg.get_srcSystem()
        if msg.get_type() == "BAD_DATA" or sysid != expected_sysid:
            return
        if msg.get_srcComponent() != AUTOPILOT_COMPID:
            return
        kind = msg.get_type()
        if sysid == self.master_sysid and hasattr(msg, "time_boot_ms"):
            self.time_s = msg.time_boot_ms / 1000.0
            self.clock_known = True
        self.last_seen_s[sysid] = self.time_s
        if kind == "COMMAND_ACK":
            self._acks[(sysid, msg.command)] = msg.result
        elif kind == "HEARTBEAT":
            self.armed[sysid] = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "HOME_POSITION":
            self.homes[sysid] = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3)
        elif kind == "GLOBAL_POSITION_INT":
            self.relative_alt_m[sysid] = msg.relative_alt / 1000.0
        if kind == "GPS_RAW_INT":
            self.gps_fix[sysid] = msg.fix_type
        estimator = self.estimators.get(sysid)
        if estimator is not None:
            started = time.process_time()
            estimator.feed(msg)
            self.ekf_cpu_s += time.process_time() - started
            self.ekf_messages += 1
        self.on_message(msg)

    def start_estimators(self) -> None:
        """Home is the midpoint of the two drones' homes; both estimators work from it."""
        (lat1, lon1, alt1), (lat2, lon2, alt2) = (
            self.homes[self.master_sysid],
            self.homes[self.slave_sysid],
        )
        self.origin = GeoOrigin((lat1 + lat2) / 2, (lon1 + lon2) / 2, (alt1 + alt2) / 2)
        for sysid in (self.master_sysid, self.slave_sysid):
            self.estimators[sysid] = DroneEstimator(self.config.estimator, self.origin)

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
        if sysid == self.master_sysid:
            self._send_on(self.own, "autopilot", msg)
        else:
            self.send_radio(msg)

    def send_radio(self, msg: mavlink.MAVLink_message) -> None:
        self._send_on(self.radio, "radio", msg)

    def _send_on(self, conn: mavutil.mavfile, name: str, msg: mavlink.MAVLink_message) -> None:
        try:
            conn.mav.send(msg)
        except OSError as exc:
            raise MissionError(f"cannot send on the {name} link: {exc.strerror or exc}") from None
        self._log(name, msg)

    def command(self, sysids: tuple[int, ...], command: int, *params: float) -> None:
        """COMMAND_LONG to each drone at once; wait for every ACK and require ACCEPTED."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for sysid in sysids:
            self._acks.pop((sysid, command), None)
            self.send(
                sysid, mavlink.MAVLink_command_long_message(sysid, AUTOPILOT_COMPID, command, 0, *p)
            )
        name = mavlink.enums["MAV_CMD"][command].name
        self.wait_until(
            lambda: all((s, command) in self._acks for s in sysids), 5.0, f"{name} acknowledged"
        )
        refused = {s: self._acks[(s, command)] for s in sysids if self._acks[(s, command)] != 0}
        if refused:
            results = ", ".join(
                f"drone {s}: {mavlink.enums['MAV_RESULT'][r].name}" for s, r in refused.items()
            )
            raise MissionError(f"{name} refused ({results})")

    def positions_ned_m(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            self.estimators[self.master_sysid].pos_ned_m,
            self.estimators[self.slave_sysid].pos_ned_m,
        )


def _telemetry_ok(mav: mavlink.MAVLink, msg_id: int) -> bool:
    """The slave forwards its autopilot's telemetry unprocessed, so it arrives unsigned."""
    return True
