"""A pymavlink client of a running ``flightsim sitl``, with waits on the vehicle's own clock.

Simulated time is read from the time_boot_ms of the messages the vehicle sends, so a timeout
means the same at any speed-up. A wall-clock backstop only guards against a stalled process.
Like the companions, a client answers the vehicle's TIMESYNC requests as it reads, so that
the SITL does not run away from a test that a busy machine slows down; each read on one client
reads the others' queues too, so that a test waiting on one vehicle holds none of them back.
"""

from __future__ import annotations

import math
import time

from processes import INSTANCE
from pymavlink import mavutil

from flightsim.mavlink.telemetry import DEFAULT_INTERVALS_S
from flightsim.sitl.link import tcp_port
from mav_common.protocol import timesync_answer

WALL_BACKSTOP_S = 60.0


class WaitTimeoutError(AssertionError):
    """A wait ran out of simulated (or backstop wall) time."""


class SimLink:
    """Vehicle ``sysid`` of this test process's SITL; ``pace=False`` leaves its TIMESYNC
    requests unanswered (a client the SITL does not wait for: one read through ``conn``)."""

    _open: list[SimLink] = []  # every client open in this process, read together

    def __init__(self, sysid: int, pace: bool = True) -> None:
        self.sysid = sysid
        self.pace = pace
        port = tcp_port(sysid - 1, INSTANCE)
        self.conn = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{port}", source_system=255, source_component=190, autoreconnect=False
        )
        self.sim_time_s = 0.0
        self.clock_at: float | None = None  # None until a timestamped message arrives
        self.last: dict[str, object] = {}
        SimLink._open.append(self)
        self.ask_for_streams()

    def ask_for_streams(self) -> None:
        """As a ground station does on connecting (ArduCopter streams nothing unasked but its
        heartbeat): each stream at its default rate."""
        for msg_id, interval_s in DEFAULT_INTERVALS_S.items():
            self.conn.mav.command_long_send(
                self.sysid,
                1,
                mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                msg_id,
                interval_s * 1e6,
                0,
                0,
                0,
                0,
                0,
            )

    def close(self) -> None:
        if self in SimLink._open:
            SimLink._open.remove(self)
            self.conn.close()

    @classmethod
    def close_all(cls) -> None:
        """Close every client still open: a test's clients end with it."""
        for link in list(cls._open):
            link.close()

    def recv(self, wall_timeout_s: float = 5.0):
        msg = self.conn.recv_match(blocking=True, timeout=wall_timeout_s)
        if msg is None:
            raise WaitTimeoutError(f"vehicle {self.sysid} sent nothing for {wall_timeout_s} s")
        self._note(msg)
        for other in SimLink._open:
            if other is not self and other.pace:
                other.drain()
        return msg

    def _note(self, msg) -> None:
        answer = timesync_answer(msg) if self.pace else None
        if answer is not None:
            self.conn.mav.send(answer)
        if msg.get_srcSystem() == self.sysid:
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None:
                self.sim_time_s = boot_ms / 1000.0
                self.clock_at = self.sim_time_s
            self.last[msg.get_type()] = msg

    def drain(self) -> None:
        """Read whatever has queued up while nobody was reading (keeps ``last`` up to date)."""
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            self._note(msg)

    def wait(self, predicate, timeout_s: float, what: str, fresh: bool = True):
        """Read messages until ``predicate(msg)`` is true; ``timeout_s`` is simulated time.

        ``fresh`` first reads away whatever queued up, so that the timeout runs from the
        vehicle's present even when this client has fallen behind; a wait for the answer
        to something just sent passes False, since the answer may already be queued.
        """
        if fresh:
            self.drain()
        start_s = self.clock_at  # None on a new link: its clock starts with the first stamp
        wall_deadline = time.monotonic() + WALL_BACKSTOP_S
        while True:
            msg = self.recv()
            if msg.get_srcSystem() == self.sysid and predicate(msg):
                return msg
            if start_s is None:
                start_s = self.clock_at
            elif self.sim_time_s > start_s + timeout_s or time.monotonic() > wall_deadline:
                raise WaitTimeoutError(
                    f"vehicle {self.sysid}: timed out after {timeout_s:g} s (sim) "
                    f"waiting for {what}"
                )

    def wait_message(
        self, kind: str, timeout_s: float = 5.0, condition=lambda m: True, fresh: bool = True
    ):
        return self.wait(lambda m: m.get_type() == kind and condition(m), timeout_s, kind, fresh)

    def wait_altitude(self, min_m: float, max_m: float, timeout_s: float):
        return self.wait_message(
            "GLOBAL_POSITION_INT", timeout_s, lambda m: min_m <= m.relative_alt / 1000 <= max_m
        )

    def wait_groundspeed(self, min_mps: float, max_mps: float, timeout_s: float):
        return self.wait_message(
            "GLOBAL_POSITION_INT",
            timeout_s,
            lambda m: min_mps <= math.hypot(m.vx, m.vy) / 100 <= max_mps,
        )

    def wait_armed(self, armed: bool, timeout_s: float):
        flag = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return self.wait_message(
            "HEARTBEAT", timeout_s, lambda m: bool(m.base_mode & flag) == armed
        )

    def wait_gps_fix(self, timeout_s: float = 10.0):
        return self.wait_message("GPS_RAW_INT", timeout_s, lambda m: m.fix_type >= 3)

    def wait_ready_to_arm(self, timeout_s: float = 20.0):
        """SYS_STATUS's pre-arm check healthy: the autopilot would arm."""
        prearm = mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK
        return self.wait_message(
            "SYS_STATUS", timeout_s, lambda m: bool(m.onboard_control_sensors_health & prearm)
        )

    def command(self, command: int, *params: float, timeout_s: float = 5.0) -> int:
        """COMMAND_LONG; returns the COMMAND_ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        self.drain()
        self.conn.mav.command_long_send(self.sysid, 1, command, 0, *p)
        ack = self.wait_message(
            "COMMAND_ACK", timeout_s, lambda m: m.command == command, fresh=False
        )
        return ack.result

    def set_mode(self, name: str) -> int:
        mode = mavutil.mode_mapping_bynumber(mavutil.mavlink.MAV_TYPE_QUADROTOR)
        number = {v: k for k, v in mode.items()}[name]
        return self.command(
            mavutil.mavlink.MAV_CMD_DO_SET_MODE,
            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            number,
        )

    def send_velocity(self, vn: float, ve: float, vd: float, yaw_rate: float = 0.0) -> None:
        self.conn.mav.set_position_target_local_ned_send(
            0,
            self.sysid,
            1,
            mavutil.mavlink.MAV_FRAME_LOCAL_NED,
            0b0000_0101_1100_0111,  # velocity + yaw rate
            0,
            0,
            0,
            vn,
            ve,
            vd,
            0,
            0,
            0,
            0,
            yaw_rate,
        )

    def take_off(self, alt_m: float) -> None:
        take_off_together([self], alt_m)


def take_off_together(links: list[SimLink], alt_m: float) -> None:
    """GUIDED, arm and take off each vehicle, one step at a time for all, so the object lifts
    evenly."""
    ok = mavutil.mavlink.MAV_RESULT_ACCEPTED
    for link in links:
        link.wait_ready_to_arm()
    for link in links:
        assert link.set_mode("GUIDED") == ok
    for link in links:
        assert link.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ok
    for link in links:
        assert link.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == ok
