"""The faults a session makes besides the SITL's own (``--fault T:KIND:DRONE``), each at a
simulated time read from the SITL's UDP telemetry, as a ground station hears it:

- ``master-dies``, ``slave-dies``: that companion is killed (SIGKILL);
- ``gcs-rtl``: a ground station (sysid 255) switches the drone to RTL;
- ``low-battery``: a ground station sets the drone's BATT_FS_LOW_ACT to RTL and raises its
  BATT_LOW_VOLT above the pack's voltage, so that its low-battery failsafe fires after
  BATT_LOW_TIMER.

A ground station's command is sent over its own TCP connection to the drone's SITL port, again
until the drone shows it done, within GCS_TIMEOUT_S of simulated time. On the real firmware
(session --ardupilot) the SITL's own faults are made by a ground station too: the same SIM_
parameters (flightsim's are ArduPilot's), set on the firmware.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.cli import FaultSpec
from mav_common.errors import UserError
from mav_common.gcs_failsafe import ParamSetter
from mav_common.protocol import AUTOPILOT_COMPID, Mode, read_in_turn, set_mode, timesync_answer
from mav_common.stream_requests import AutopilotRequests

KINDS = ("master-dies", "slave-dies", "gcs-rtl", "low-battery")
GCS_SYSID = 255  # a ground station's, as MAVProxy's and Mission Planner's
GCS_TIMEOUT_S = 10.0  # simulated seconds a ground station's command gets to take effect
RESEND_S = 1.0
CLOCK_STALL_S = 30.0  # wall seconds without the drones' clock moving: the SITL has gone
LOW_BATTERY_V = 13.0  # BATT_LOW_VOLT raised to this: above a full 3S pack's 12.6 V
CLOCK_INTERVAL_S = 0.2  # SYSTEM_TIME asked of each drone on the session's own link


@dataclass
class Clock:
    """Each drone's simulated time and armed state, from its UDP telemetry stream, as a ground
    station hears it. While the session has a fault still to make, it also keeps a TCP
    connection to each of ``autopilots`` and answers their TIMESYNC requests there, so that
    the world waits for the session as for the companions (flightsim/sitl/pacing.py): the fault is
    made at its simulated time, however late a busy machine lets the session look."""

    ports: list[int]
    autopilots: list[str]
    time_s: float = 0.0
    armed: dict[int, bool] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._links = [
            mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=GCS_SYSID)
            for port in self.ports
        ]
        # A clock asked of each drone on its link (ArduCopter streams nothing unasked).
        self._asks = [
            AutopilotRequests(sysid, {mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: CLOCK_INTERVAL_S})
            for sysid in range(1, len(self.ports) + 1)
        ]
        self._pacing: list[mavutil.mavfile] = []

    def keep_pace(self) -> None:
        """Connect to each autopilot and answer its TIMESYNC requests from the next poll on
        (once: connected, it stays so until ``stop_pacing``)."""
        if not self._pacing:
            self._pacing = [
                mavutil.mavlink_connection(url, source_system=GCS_SYSID, autoreconnect=False)
                for url in self.autopilots
            ]

    def stop_pacing(self) -> None:
        """Close the TCP connections: the world no longer waits for the session."""
        for link in self._pacing:
            link.close()
        self._pacing = []

    def poll(self) -> None:
        links = self._links + self._pacing
        for index, msg in read_in_turn([link.recv_msg for link in links]):
            answer = timesync_answer(msg) if index >= len(self._links) else None
            if answer is not None:
                links[index].mav.send(answer)
            if index < len(self._links):
                for ask in self._asks[index].on_message(msg):
                    links[index].mav.send(ask)
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None:
                self.time_s = max(self.time_s, boot_ms / 1000.0)
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == AUTOPILOT_COMPID:
                armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.armed[msg.get_srcSystem()] = armed

    def close(self) -> None:
        self.stop_pacing()
        for link in self._links:
            link.close()


def ground_station(url: str, sysid: int, kind: str, clock: Clock) -> str:
    """A ground station on ``url`` does ``kind`` to drone ``sysid``; what it did."""
    if kind == "gcs-rtl":
        gcs = mavutil.mavlink_connection(url, source_system=GCS_SYSID, autoreconnect=False)
        try:
            _until(gcs, clock, lambda: [set_mode(sysid, Mode.RTL)], _mode_is(sysid, Mode.RTL))
        finally:
            gcs.close()
        return "a ground station set RTL"
    set_params(url, sysid, {"BATT_FS_LOW_ACT": 2.0, "BATT_LOW_VOLT": LOW_BATTERY_V}, clock)
    return f"a ground station set BATT_FS_LOW_ACT 2 (RTL) and BATT_LOW_VOLT {LOW_BATTERY_V:g} V"


def set_params(url: str, sysid: int, params: dict[str, float], clock: Clock) -> str:
    """A ground station on ``url`` sets ``params`` on drone ``sysid``, read back; what it set."""
    gcs = mavutil.mavlink_connection(url, source_system=GCS_SYSID, autoreconnect=False)
    setter = ParamSetter(sysid, AUTOPILOT_COMPID, params)

    def confirmed(msg: mavlink.MAVLink_message) -> bool:
        if msg.get_type() == "PARAM_VALUE":
            setter.heard(msg, msg.get_srcSystem())
        return setter.done

    try:
        _until(gcs, clock, lambda: setter.due(clock.time_s), confirmed)
    finally:
        gcs.close()
    return "a ground station set " + ", ".join(f"{k} {v:g}" for k, v in params.items())


def _mode_is(sysid: int, mode: Mode) -> Callable[[mavlink.MAVLink_message], bool]:
    return lambda msg: (
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcSystem() == sysid
        and msg.get_srcComponent() == AUTOPILOT_COMPID
        and msg.custom_mode == mode
    )


def _until(
    gcs: mavutil.mavfile,
    clock: Clock,
    messages: Callable[[], list[mavlink.MAVLink_message]],
    done: Callable[[mavlink.MAVLink_message], bool],
) -> None:
    """Send ``messages()`` every RESEND_S (simulated) until a message ``done`` arrives; the
    drones' clock standing still for CLOCK_STALL_S of wall time (a SITL gone) ends it too."""
    clock.poll()
    start_s = next_s = clock.time_s
    moved_s, moved_wall = clock.time_s, time.monotonic()
    while clock.time_s - start_s < GCS_TIMEOUT_S:
        if clock.time_s != moved_s:
            moved_s, moved_wall = clock.time_s, time.monotonic()
        elif time.monotonic() - moved_wall > CLOCK_STALL_S:
            raise UserError(f"the drones' clock stood still for {CLOCK_STALL_S:g} s (wall)")
        if clock.time_s >= next_s:
            for msg in messages():
                gcs.mav.send(msg)
            next_s = clock.time_s + RESEND_S
        msg = gcs.recv_match(blocking=True, timeout=0.05)
        if msg is not None and done(msg):
            return
        clock.poll()
    raise UserError(f"the ground station's command was not done within {GCS_TIMEOUT_S:g} s (sim)")


def split(faults: list[FaultSpec], sitl_kinds: set[str]) -> tuple[list[str], list[FaultSpec]]:
    """The SITL's ``--fault`` arguments, and the faults the session makes itself."""
    sitl = [arg for f in faults if f.kind in sitl_kinds for arg in ("--fault", str(f))]
    return sitl, [f for f in faults if f.kind not in sitl_kinds]
