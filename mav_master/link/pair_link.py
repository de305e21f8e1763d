"""What the master knows of both drones, whatever carries their messages.

``PairLink`` reads a ``Transport``, mirrors each drone's reports, feeds the pair's estimates
(``pair``, estimation/pair_state.py), keeps the simulated clock (the master's own autopilot's
time_boot_ms) and each link's lag, and sends commands and parameters to either drone, waiting
until each has done it. A live flight's transport is the two sockets of ``SocketTransport``;
training's is the in-process ``SimBus``. The mission above it is the same for both.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.cpu import CpuAccount, Uncounted
from mav_common.errors import UserError
from mav_common.gcs_failsafe import ParamSetter, gcs_heartbeat
from mav_common.protocol import AUTOPILOT_COMPID, home_of
from mav_common.stream_requests import AutopilotRequests
from mav_master.config import MasterConfig
from mav_master.estimation.pair_state import PairState
from mav_master.link.command_exchange import ACK_TIMEOUT_S, CommandExchange
from mav_master.link.stream_rates import master_streams

POLL_S = 0.02  # the longest wait for input: wall time live, simulated time in-process
ROUND_TRIPS_KEPT = 4  # the latest TIMESYNC answers a drone's round trip is taken from
CLOCK_WALL_TIMEOUT_S = 30.0  # wall seconds for the own autopilot's first timestamp
LAG_PROBE_EVERY_S = 0.5  # simulated time between TIMESYNC requests to each autopilot
MOTOR_SAMPLES_KEPT = 64  # SERVO_OUTPUT_RAW reports kept per drone
# EKF_STATUS_REPORT flags an autopilot's estimate needs for arming in GUIDED (ArduCopter's
# "Need Position Estimate" until they are set), and those that mean it cannot be trusted.
EKF_NEEDED = (
    mavlink.EKF_ATTITUDE
    | mavlink.EKF_VELOCITY_HORIZ
    | mavlink.EKF_VELOCITY_VERT
    | mavlink.EKF_POS_HORIZ_ABS
    | mavlink.EKF_POS_VERT_ABS
)
EKF_UNTRUSTED = mavlink.EKF_CONST_POS_MODE | mavlink.EKF_UNINITIALIZED | mavlink.EKF_GPS_GLITCHING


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
        # Where the master's CPU goes (its --stats); without an account, it is not counted.
        self.cpu: CpuAccount | Uncounted = cpu or Uncounted()
        self.master_sysid = config.link.sysid
        self.slave_sysid = config.link.slave_sysid
        self.time_s = 0.0
        self.first_time_s: float | None = None  # the clock's first reading
        self.clock_known = False
        self.last_seen_s: dict[int, float] = {}  # by sysid, on the master's clock
        self.clocks_s: dict[int, float] = {}  # each drone's own clock, as last heard
        self.homes: dict[int, tuple[float, float, float]] = {}
        self.gps_fix: dict[int, int] = {}
        self.armed: dict[int, bool] = {}
        self.modes: dict[int, int] = {}  # each drone's Copter mode, from its heartbeat
        self.landed_states: dict[int, int] = {}  # MAV_LANDED_STATE, from EXTENDED_SYS_STATE
        self.heights_m: dict[int, float] = {}  # above home, GLOBAL_POSITION_INT's relative_alt
        # SYS_STATUS's pre-arm check (enabled and healthy, or not enabled), and EKF_STATUS_REPORT's
        # flags: each autopilot's own readiness to arm.
        self.prearm_ok: dict[int, bool] = {}
        self.ekf_flags: dict[int, int] = {}
        # What the master asks of each autopilot (streams, and the own one's firmware release).
        self.requests = {
            sysid: AutopilotRequests(sysid, intervals, ask_version=sysid == self.master_sysid)
            for sysid, intervals in master_streams(config).items()
        }
        self.pair = PairState(config, (self.master_sysid, self.slave_sysid))
        # Per (sysid, command): the results of its acknowledgements since it was last sent
        # afresh, each with the serial number of the message that carried it.
        self.acks: dict[tuple[int, int], list[tuple[int, int]]] = {}
        self.serial = 0  # counts the messages handled
        self.report_serial: dict[tuple[int, str], int] = {}  # (sysid, kind): the newest
        self._next_heartbeat_s = 0.0
        self._next_probe_s = 0.0
        # How late the master hears each drone, in simulated seconds, by TIMESYNC: the drone's
        # clock when it answered a request, less the drone's clock as the master had heard
        # it when it sent the request; for drone 2 that is the whole way through the radio
        # link and the slave, both ways. One entry per answer: (time_s, sysid, lag_s).
        self.lags_s: list[tuple[float, int, float]] = []
        self._probes: set[tuple[int, int]] = set()  # (sysid, ts1 in ns) of requests sent
        # COMMAND_LONGs asked for (one a drone addressed), and sent, re-sends too, by command.
        self.commands: Counter[str] = Counter()
        self.sends: Counter[str] = Counter()
        self._param_setter: ParamSetter | None = None  # parameters being set, on one drone
        # What the autopilots said (STATUSTEXT): (master's time, sysid, severity, text).
        self.texts: list[tuple[float, int, int, str]] = []
        # Each drone's motor outputs (SERVO_OUTPUT_RAW, PWM, motor 1 first), newest last.
        self.motor_pwm: dict[int, deque[tuple[float, tuple[int, ...]]]] = {}

    # --- reading ----------------------------------------------------------------------------

    def poll(self, wait_s: float = POLL_S) -> None:
        with self.cpu.part("receive"):
            received = self.transport.receive(wait_s)
        for link_sysid, msg in received:
            self._handle(msg, link_sysid)
        if self.clock_known and self.time_s >= self._next_probe_s:
            self._next_probe_s = self.time_s + LAG_PROBE_EVERY_S
            for sysid, clock_s in self.clocks_s.items():
                ts1_ns = round(clock_s * 1e9)
                self._probes.add((sysid, ts1_ns))
                self.send(sysid, mavlink.MAVLink_timesync_message(0, ts1_ns))
        if self.time_s >= self._next_heartbeat_s:
            # To the slave (its failsafe's), and to the own autopilot (its GCS failsafe's).
            self._next_heartbeat_s = self.time_s + 1.0 / self.config.link.heartbeat_hz
            for sysid in (self.slave_sysid, self.master_sysid):
                self.send(sysid, gcs_heartbeat())
        setter = self._param_setter
        if setter is not None and self.clock_known:
            for msg in setter.due(self.time_s):
                self.send(setter.target[0], msg)

    def _handle(self, msg: mavlink.MAVLink_message, link_sysid: int) -> None:
        """Only a drone's own autopilot, on that drone's link, is believed."""
        sysid = msg.get_srcSystem()
        if msg.get_type() == "BAD_DATA" or sysid != link_sysid:
            return
        if msg.get_srcComponent() != AUTOPILOT_COMPID:
            return
        kind = msg.get_type()
        requests = self.requests.get(sysid)
        if requests is not None:
            for ask in requests.on_message(msg):
                self.send(sysid, ask)
        if hasattr(msg, "time_boot_ms"):
            self.clocks_s[sysid] = msg.time_boot_ms / 1000.0
            if sysid == self.master_sysid:
                self.time_s = self.clocks_s[sysid]
                if not self.clock_known:
                    self.first_time_s, self.clock_known = self.time_s, True
        self.last_seen_s[sysid] = self.time_s
        self.serial += 1
        note = _NOTES.get(kind)
        if note is not None:
            note(self, sysid, msg)
        self.pair.feed(sysid, msg, self.time_s, self.cpu)

    # --- what each kind of report says, noted ---------------------------------------------

    def _note_ack(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.acks.setdefault((sysid, msg.command), []).append((msg.result, self.serial))

    def _note_heartbeat(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.armed[sysid] = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.modes[sysid] = msg.custom_mode
        self.report_serial[(sysid, "HEARTBEAT")] = self.serial

    def _note_landed_state(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.landed_states[sysid] = msg.landed_state
        self.report_serial[(sysid, "EXTENDED_SYS_STATE")] = self.serial

    def _note_timesync(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        if msg.tc1 != 0 and (sysid, msg.ts1) in self._probes:  # an answer to one of ours
            self._probes.discard((sysid, msg.ts1))
            self.lags_s.append((self.time_s, sysid, max(0.0, (msg.tc1 - msg.ts1) / 1e9)))

    def _note_home(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.homes[sysid] = home_of(msg)

    def _note_fix(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.gps_fix[sysid] = msg.fix_type

    def _note_height(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.heights_m[sysid] = msg.relative_alt / 1000.0

    def _note_prearm(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        checked = msg.onboard_control_sensors_enabled & prearm
        self.prearm_ok[sysid] = not checked or bool(msg.onboard_control_sensors_health & prearm)

    def _note_ekf(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.ekf_flags[sysid] = msg.flags

    def _note_text(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        self.texts.append((self.time_s, sysid, msg.severity, msg.text))

    def _note_motors(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        outputs = (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw)
        kept = self.motor_pwm.setdefault(sysid, deque(maxlen=MOTOR_SAMPLES_KEPT))
        kept.append((self.time_s, outputs))

    def _note_param(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        if self._param_setter is not None:
            self._param_setter.heard(msg, sysid)

    def ready_to_arm(self, sysid: int) -> bool:
        """Drone ``sysid``'s autopilot says it would arm: its pre-arm checks pass, and its
        EKF has a position it trusts."""
        flags = self.ekf_flags.get(sysid, 0)
        return (
            self.prearm_ok.get(sysid, False)
            and flags & EKF_NEEDED == EKF_NEEDED
            and not flags & EKF_UNTRUSTED
        )

    def texts_of(self, sysid: int, since: int = 0) -> list[str]:
        """What drone ``sysid``'s autopilot said (STATUSTEXT), from entry ``since`` of
        ``texts`` on."""
        return [text for _, s, _, text in self.texts[since:] if s == sysid]

    def round_trip_s(self, sysid: int) -> float:
        """Drone ``sysid``'s round trip of late, by its latest TIMESYNC answers (0 before
        any)."""
        return max(self._recent_lags_s(sysid), default=0.0)

    def _recent_lags_s(self, sysid: int) -> list[float]:
        """Drone ``sysid``'s latest ROUND_TRIPS_KEPT TIMESYNC round trips."""
        lags = [lag for _, s, lag in self.lags_s[-2 * ROUND_TRIPS_KEPT :] if s == sysid]
        return lags[-ROUND_TRIPS_KEPT:]

    def lags_since(self, sysid: int, since_s: float) -> list[float]:
        """How late the master has heard drone ``sysid`` since ``since_s`` (the master's
        clock), by each TIMESYNC answer that came. A request unanswered is not counted: on a
        lossy link it is as likely lost as late."""
        return [lag for t_s, s, lag in self.lags_s if s == sysid and t_s >= since_s]

    # --- waiting ----------------------------------------------------------------------------

    def wait_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Poll until ``done()``; raise MissionError after ``timeout_s`` of simulated time."""
        # The clock is the own autopilot's, once it has spoken: until then, a wall-time limit.
        give_up_wall_s = time.monotonic() + CLOCK_WALL_TIMEOUT_S
        while not self.clock_known:
            if time.monotonic() > give_up_wall_s:
                raise MissionError(
                    f"no timestamped message from drone {self.master_sysid}'s autopilot within "
                    f"{CLOCK_WALL_TIMEOUT_S:g} s of wall time, waiting for {what}"
                )
            self.poll()
        start = self.time_s
        while not done():
            if self.time_s - start > timeout_s:
                raise MissionError(f"timed out after {timeout_s:g} s (sim) waiting for {what}")
            self.poll()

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

    def set_params(self, sysid: int, params: dict[str, float]) -> None:
        """PARAM_SET each of ``params`` on drone ``sysid``'s autopilot, again until its
        PARAM_VALUE shows the value; MissionError when one is not within ACK_TIMEOUT_S."""
        setter = self._param_setter = ParamSetter(sysid, AUTOPILOT_COMPID, params)
        try:
            self.wait_until(
                lambda: setter.done, ACK_TIMEOUT_S, f"drone {sysid} to confirm its parameters"
            )
        except MissionError:
            raise MissionError(
                f"drone {sysid}'s autopilot did not confirm {', '.join(setter.missing())} "
                f"within {ACK_TIMEOUT_S:g} s (sim)"
            ) from None
        finally:
            self._param_setter = None

    def command(
        self,
        sysids: tuple[int, ...],
        command: int,
        *params: float,
    ) -> None:
        """COMMAND_LONG to each drone at once; return once each has done it (command_exchange.py
        says when a drone has, and when it is sent again). MissionError on a refusal that
        stands, or when a drone has not done it within ACK_TIMEOUT_S."""
        for sysid in sysids:
            self.acks.pop((sysid, command), None)
        texts_since = len(self.texts)  # a refusal's reasons are said after the command
        exchange = CommandExchange(self, sysids, command, params)
        self.commands[exchange.name] += len(sysids)
        who = ", ".join(f"drone {s}" for s in sysids)
        try:
            self.wait_until(exchange.step, ACK_TIMEOUT_S, f"{exchange.name} acknowledged by {who}")
        finally:
            self.sends[exchange.name] += exchange.sends
        if exchange.refused:
            results = ", ".join(
                f"drone {s}: {mavlink.enums['MAV_RESULT'][r].name}"
                + "".join(f' "{text}"' for text in self.texts_of(s, texts_since))
                for s, r in exchange.refused.items()
            )
            raise MissionError(f"{exchange.name} refused ({results})")


# Each kind of report PairLink keeps, and the method that notes it.
_NOTES: dict[str, Callable[[PairLink, int, mavlink.MAVLink_message], None]] = {
    "COMMAND_ACK": PairLink._note_ack,
    "HEARTBEAT": PairLink._note_heartbeat,
    "EXTENDED_SYS_STATE": PairLink._note_landed_state,
    "TIMESYNC": PairLink._note_timesync,
    "HOME_POSITION": PairLink._note_home,
    "GPS_RAW_INT": PairLink._note_fix,
    "GLOBAL_POSITION_INT": PairLink._note_height,
    "SYS_STATUS": PairLink._note_prearm,
    "EKF_STATUS_REPORT": PairLink._note_ekf,
    "STATUSTEXT": PairLink._note_text,
    "SERVO_OUTPUT_RAW": PairLink._note_motors,
    "PARAM_VALUE": PairLink._note_param,
}
