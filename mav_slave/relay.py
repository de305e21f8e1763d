"""The slave's relay: telemetry up, signed, the master's checked commands down, failsafe.

Telemetry goes up as the autopilot sent it, signed again for the radio link. Only
MAVLink-2-signed messages from the master's sysid and compid pass down, and only those on the
allow-list with finite values inside the limits; everything else is dropped and counted. If
nothing valid arrives from the master for FS_TIMEOUT (the autopilot's simulated clock), the
relay holds its drone in BRAKE, and lands it after ``land_after_s`` more.

At start-up the relay asks its autopilot for its firmware's release and for the clock it
runs its failsafe on (ArduCopter sends nothing unasked but its heartbeat), then sets its GCS
failsafe, with itself as the GCS (mav_common/gcs_failsafe.py), by the release's parameter names, and
keeps it fed with a heartbeat a second: if this companion dies, the autopilot lands the drone
after the same silence as the relay's own failsafe would.

Up the radio goes only what the master uses (``uplink`` in slave.toml), each stream thinned
to ``max_stream_hz``: a 57600-baud radio carries 5.7 kB/s, shared by both directions.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.cpu import CpuAccount
from mav_common.gcs_failsafe import (
    HEARTBEAT_S,
    ParamSetter,
    describe,
    gcs_failsafe_params,
    gcs_heartbeat,
)
from mav_common.protocol import (
    AUTOPILOT_COMPID,
    IGNORE_ACC,
    IGNORE_POS,
    Mode,
    read_in_turn,
    set_mode,
    timesync_answer,
)
from mav_common.signed_link import refusal, signed_forward
from mav_common.stream_requests import AutopilotRequests
from mav_common.tlog import TlogWriter
from mav_slave.config import LimitsConfig, SlaveConfig

_IGNORE_POS_ACC = IGNORE_POS | IGNORE_ACC
CLOCK_INTERVAL_S = 0.1  # SYSTEM_TIME: the relay's own clock, its failsafe's, asked of its autopilot
# Up the radio whatever their rate: answers and events, not streams.
_EVENTS = frozenset({"HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "TIMESYNC"})
_ALLOWED_MODES = frozenset({Mode.GUIDED, Mode.LOITER, Mode.BRAKE, Mode.LAND})
_ALLOWED_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
    }
)


@dataclass
class RelayStats:
    relayed: Counter[str] = field(default_factory=Counter)
    dropped: Counter[str] = field(default_factory=Counter)
    kept_off_radio: Counter[str] = field(default_factory=Counter)  # by message: not for the master
    thinned: Counter[str] = field(default_factory=Counter)  # by stream: over max_stream_hz
    radio_bytes: Counter[str] = field(default_factory=Counter)  # "up" and "down", whole frames
    telemetry_up: int = 0
    commands: int = 0
    failsafe: list[str] = field(default_factory=list)
    cpu: CpuAccount = field(default_factory=CpuAccount)  # where the slave's CPU goes
    first_time_s: float | None = None  # the autopilot's clock, first and last heard
    time_s: float | None = None

    def as_dict(self) -> dict[str, object]:
        per_command = ("command checks", "relay to autopilot")
        command_s = sum(self.cpu.seconds[k] for k in per_command)
        span_s = None if self.first_time_s is None else self.time_s - self.first_time_s
        return {
            "relayed": dict(self.relayed),
            "dropped": dict(self.dropped),
            "kept_off_radio": dict(self.kept_off_radio),
            "thinned": dict(self.thinned),
            "telemetry_up": self.telemetry_up,
            "radio_bytes": dict(self.radio_bytes),
            "radio_bytes_per_s": (
                {k: round(n / span_s, 1) for k, n in self.radio_bytes.items()} if span_s else None
            ),
            "commands": self.commands,
            "cpu_per_command_us": 1e6 * command_s / self.commands if self.commands else None,
            "failsafe": self.failsafe,
            "cpu": self.cpu.as_dict(span_s),
        }


class Relay:
    def __init__(
        self,
        config: SlaveConfig,
        autopilot: mavutil.mavfile,
        radio: mavutil.mavfile,
        key: bytes,
        tlogs: dict[str, TlogWriter] | None = None,
        on_failsafe: Callable[[str], None] = lambda line: None,
        say: Callable[[str], None] = lambda line: None,
    ) -> None:
        self.config = config
        self.on_failsafe = on_failsafe
        self.say = say
        self.autopilot = autopilot
        self.radio = radio
        self.key = key
        radio.setup_signing(key, sign_outgoing=True)
        self.tlogs = tlogs or {}
        self.stats = RelayStats()
        cpu = self.stats.cpu
        # pymavlink checks each signature while it parses: counted on its own.
        radio.mav.check_signature = cpu.timed("signature checks", radio.mav.check_signature)
        self.time_s: float | None = None  # the autopilot's clock
        self.armed = False
        self.last_master_s: float | None = None
        self.holding_since_s: float | None = None
        self.landing = False
        fs = config.failsafe
        sysid = config.link.sysid
        self.requests = AutopilotRequests(
            sysid, {mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: CLOCK_INTERVAL_S}, ask_version=True
        )
        self.gcs_params = gcs_failsafe_params(sysid, fs.fs_timeout_s + fs.land_after_s)
        self._gcs_setter: ParamSetter | None = None  # once the firmware's release is known
        self._gcs_said = False
        self._next_heartbeat_s = 0.0
        self._uplink = frozenset(config.uplink.messages)
        self._stream_gap_s = 1.0 / config.uplink.max_stream_hz
        self._last_up_s: dict[str, float] = {}  # by stream: when it last went up

    # --- the loop ---------------------------------------------------------------------------

    def poll(self) -> None:
        """Handle what waits on both links, a message from each in turn, then check the
        failsafe."""
        timed = self.stats.cpu.timed
        readers = (
            timed("parse autopilot", self.autopilot.recv_msg),
            timed("parse radio", self.radio.recv_msg),
        )
        for index, msg in read_in_turn(readers):
            (self._from_autopilot, self._from_radio)[index](msg)
        self._keep_gcs_failsafe()
        self._failsafe()

    def _keep_gcs_failsafe(self) -> None:
        """Set the autopilot's GCS failsafe until it is confirmed, and feed it a heartbeat."""
        now = self.time_s
        if now is None:
            return
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + HEARTBEAT_S
            self._to_autopilot(gcs_heartbeat())
        firmware = self.requests.firmware
        if firmware is None:
            return
        setter = self._gcs_setter
        if setter is None:
            names = firmware.param_names(self.gcs_params)
            setter = self._gcs_setter = ParamSetter(self.config.link.sysid, AUTOPILOT_COMPID, names)
        for msg in setter.due(now):
            self._to_autopilot(msg)
        if setter.done and not self._gcs_said:
            self._gcs_said = True
            self.say(describe(self.config.link.sysid, self.gcs_params, firmware))

    def _to_autopilot(self, msg: mavlink.MAVLink_message) -> None:
        self.autopilot.mav.send(msg)
        self._log("autopilot", bytes(msg.get_msgbuf()))

    def _log(self, link: str, frame: bytes) -> None:
        tlog = self.tlogs.get(link)
        if tlog is not None:
            with self.stats.cpu.part("tlog"):
                tlog.write(frame)

    def _from_autopilot(self, msg: mavlink.MAVLink_message) -> None:
        if msg.get_type() == "BAD_DATA":
            return
        frame = bytes(msg.get_msgbuf())
        self._log("autopilot", frame)
        if msg.get_srcSystem() == self.config.link.sysid:
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None:
                self.time_s = self.stats.time_s = boot_ms / 1000.0
                if self.stats.first_time_s is None:
                    self.stats.first_time_s = self.time_s
            for ask in self.requests.on_message(msg):
                self._to_autopilot(ask)
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == AUTOPILOT_COMPID:
                self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            elif msg.get_type() == "PARAM_VALUE" and self._gcs_setter is not None:
                self._gcs_setter.heard(msg, self.config.link.sysid)
            answer = timesync_answer(msg)
            if answer is not None:  # the autopilot's question to this link: not for the radio
                self._to_autopilot(answer)
                return
        if not self._for_the_master(msg):
            return
        # Up the radio link, as the autopilot sent it, signed for the radio link.
        with self.stats.cpu.part("telemetry forwarding"):
            up = signed_forward(self.radio.mav, msg)
            self.radio.write(up)
        self._log("radio", up)
        self.stats.telemetry_up += 1
        self.stats.radio_bytes["up"] += len(up)

    def _for_the_master(self, msg: mavlink.MAVLink_message) -> bool:
        """Whether ``msg`` goes up the radio: on the uplink's list, and a stream no faster
        than max_stream_hz of the autopilot's clock (counted otherwise)."""
        kind = msg.get_type()
        if kind not in self._uplink:
            self.stats.kept_off_radio[kind] += 1
            return False
        if kind in _EVENTS or self.time_s is None:
            return True
        last_s = self._last_up_s.get(kind)
        # A stream's own jitter (a sample a millisecond early) is no excess.
        if last_s is not None and self.time_s - last_s < 0.9 * self._stream_gap_s:
            self.stats.thinned[kind] += 1
            return False
        self._last_up_s[kind] = self.time_s
        return True

    def _from_radio(self, msg: mavlink.MAVLink_message) -> None:
        if msg.get_type() == "BAD_DATA":
            self.stats.dropped[refusal(msg, self.key)] += 1
            return
        frame = bytes(msg.get_msgbuf())
        self.stats.radio_bytes["down"] += len(frame)
        self._log("radio", frame)
        with self.stats.cpu.part("command checks"):
            reason = check(msg, self.config)
        if reason is not None:
            self.stats.dropped[reason] += 1
            return
        self.last_master_s = self.time_s
        self.holding_since_s = None
        self.landing = False
        if msg.get_type() != "HEARTBEAT":
            with self.stats.cpu.part("relay to autopilot"):
                self.autopilot.mav.send(msg)
            self._log("autopilot", bytes(msg.get_msgbuf()))
            self.stats.relayed[msg.get_type()] += 1
            self.stats.commands += 1

    # --- failsafe ---------------------------------------------------------------------------

    def _failsafe(self) -> None:
        fs = self.config.failsafe
        if self.time_s is None or self.last_master_s is None or not self.armed:
            return
        silent_s = self.time_s - self.last_master_s
        if silent_s <= fs.fs_timeout_s:
            return
        if self.holding_since_s is None:
            self.holding_since_s = self.time_s
            self._set_mode(Mode.BRAKE)
            self._report(f"t = {self.time_s:.1f} s: master silent, holding")
        elif not self.landing and self.time_s - self.holding_since_s > fs.land_after_s:
            self.landing = True
            self._set_mode(Mode.LAND)
            self._report(f"t = {self.time_s:.1f} s: master still silent, landing")

    def _report(self, line: str) -> None:
        self.stats.failsafe.append(line)
        self.on_failsafe(line)

    def _set_mode(self, mode: Mode) -> None:
        self._to_autopilot(set_mode(self.config.link.sysid, mode))


def check(msg: mavlink.MAVLink_message, config: SlaveConfig) -> str | None:
    """None if ``msg`` from the radio link may pass to the autopilot, else why not."""
    link = config.link
    if (msg.get_srcSystem(), msg.get_srcComponent()) != (link.master_sysid, link.master_compid):
        return "other sender"
    if not msg.get_signed():
        return "unsigned"
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        return None
    if kind == "TIMESYNC":  # the master asking the autopilot for its time (it has no target)
        return None if msg.tc1 == 0 else "not on the allow-list"
    if getattr(msg, "target_system", None) != link.sysid:
        return "not for this drone"
    checker = _CHECKS.get(kind)
    return "not on the allow-list" if checker is None else checker(msg, config.limits)


def _finite(msg: mavlink.MAVLink_message) -> bool:
    return all(math.isfinite(v) for v in msg.to_dict().values() if isinstance(v, float))


def _check_setpoint(msg: mavlink.MAVLink_message, limits: LimitsConfig) -> str | None:
    if not _finite(msg):
        return "non-finite value"
    if msg.type_mask & _IGNORE_POS_ACC != _IGNORE_POS_ACC:
        return "setpoint not velocity-only"
    if math.hypot(msg.vx, msg.vy, msg.vz) > limits.max_speed_mps:
        return "speed over limit"
    if abs(math.degrees(msg.yaw_rate)) > limits.max_yaw_rate_dps:
        return "yaw rate over limit"
    return None


def _check_mode(msg: mavlink.MAVLink_message, limits: LimitsConfig) -> str | None:
    if not _finite(msg):
        return "non-finite value"
    return None if _mode_allowed(msg.custom_mode) else "mode not allowed"


def _check_command(msg: mavlink.MAVLink_message, limits: LimitsConfig) -> str | None:
    cmd = msg.command
    if cmd not in _ALLOWED_COMMANDS:
        return "command not on the allow-list"
    for i in range(1, 8):
        value = getattr(msg, f"param{i}")
        if not math.isfinite(value) and not (math.isnan(value) and _nan_allowed(cmd, i)):
            return "non-finite value"
    if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        if msg.param1 not in (0.0, 1.0):
            return "bad arm parameter"
        return "forced arming refused" if msg.param2 != 0.0 else None
    if cmd == mavlink.MAV_CMD_NAV_TAKEOFF and not 0.0 < msg.param7 <= limits.max_takeoff_alt_m:
        return "take-off altitude over limit"
    if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED and not (
        msg.param1 == 2 and 0.0 < msg.param2 <= limits.max_climb_mps
    ):
        return "only a climb speed within the limit"
    if cmd == mavlink.MAV_CMD_DO_SET_MODE and not _mode_allowed(msg.param2):
        return "mode not allowed"
    return None


# What may pass down the radio link besides HEARTBEAT and TIMESYNC requests, by kind, and
# the check of each.
_CHECKS: dict[str, Callable[[mavlink.MAVLink_message, LimitsConfig], str | None]] = {
    "COMMAND_LONG": _check_command,
    "SET_POSITION_TARGET_LOCAL_NED": _check_setpoint,
    "SET_MODE": _check_mode,
}


def _nan_allowed(command: int, param: int) -> bool:
    """MAVLink gives NaN a meaning in this param of ``command``: the param is reserved or empty
    (ignored), or NaN means "unchanged" (as "NaN to use the current system yaw" of
    NAV_TAKEOFF's and NAV_LAND's yaw), by the command's definition in pymavlink's dialect."""
    text = mavlink.enums["MAV_CMD"][command].param.get(param, "Reserved")
    return text.startswith(("Reserved", "Empty")) or "NaN to use" in text


def _mode_allowed(custom_mode: float) -> bool:
    try:
        return Mode(int(custom_mode)) in _ALLOWED_MODES
    except ValueError:
        return False
