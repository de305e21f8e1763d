"""The MAVLink face of one simulated vehicle, as ArduCopter shows itself to a ground station
or a companion computer.

``MavlinkVehicle`` turns incoming pymavlink messages into autopilot calls and replies, and
produces the telemetry streams at their rates. It knows nothing of sockets (see sitl/link.py). The
mission protocol is mission_protocol.py's; README.md's table lists what is supported.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.sim_params import MOTORS
from flightsim.mavlink.message_spec import Spec, spec_of
from flightsim.mavlink.mission_protocol import (
    Item,
    MissionProtocol,
    altitude_above_home_m,
    item_of,
)
from flightsim.mavlink.param_protocol import ParamProtocol, Replies
from flightsim.mavlink.setpoints import SetpointTargets
from flightsim.mavlink.stream_schedule import StreamSchedule
from flightsim.mavlink.telemetry import (
    BUILT,
    STREAM_GROUPS,
    UNASKED_INTERVALS_S,
    Telemetry,
)
from flightsim.world.world import Vehicle, World
from mav_common.firmware import DEFAULT_FIRMWARE, Firmware
from mav_common.protocol import (
    AUTOPILOT_COMPID,
    Mode,
)

# Simulated time between an autopilot's looks at its streams, in the SITL and in-process
# alike: no stream runs faster than 100 Hz, and each runs at the same rate in both.
STREAM_CHECK_S = 0.01
FORCE_DISARM_MAGIC = 21196  # ArduPilot's param2 for a forced arm/disarm
GPS_WRONG_DEG = 1e-4  # INJECT_FAILURE's "wrong" GPS: a glitch of 11 m north (SIM_GPS1_GLTCH_X)
MISSION_HANDLED = (
    "MISSION_COUNT",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_CLEAR_ALL",
    "MISSION_ACK",
)

# FLTMODE_GCSBLOCK's bit for each mode it can block (ArduCopter's numbering of its bitmask).
GCS_BLOCK_BITS = {Mode.STABILIZE: 0, Mode.AUTO: 3, Mode.GUIDED: 4, Mode.LOITER: 5, Mode.BRAKE: 12}

Params = tuple[float, float, float, float]  # a command's param1 to param4


class MavlinkVehicle:
    """Answers MAVLink for one vehicle of ``world``; sysid is its index + 1."""

    def __init__(
        self, world: World, index: int, epoch_us: int = 0, firmware: Firmware = DEFAULT_FIRMWARE
    ) -> None:
        """``epoch_us``: the Unix time (µs) at simulated time 0, for SYSTEM_TIME; ``firmware``:
        the ArduCopter release it shows itself as (its version and parameter names)."""
        self.world = world
        self.vehicle: Vehicle = world.vehicles[index]
        self.sysid = index + 1
        self.mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=AUTOPILOT_COMPID)
        ap = self.vehicle.autopilot
        self.mission = MissionProtocol(
            self.mav, self.vehicle.origin, ap.load_mission, self._home, self._flying_mission
        )
        self.telemetry = Telemetry(world, index, self.mission, epoch_us, firmware)
        # Nothing but the heartbeat streams until a link asks (SET_MESSAGE_INTERVAL,
        # REQUEST_DATA_STREAM), as ArduCopter's MAVn_ stream rates default to 0.
        self.streams = StreamSchedule(UNASKED_INTERVALS_S)
        self.dropped: Counter[str] = Counter()  # messages ignored: malformed, misaddressed, bad
        self.refused: Counter[str] = Counter()  # valid commands the autopilot turned down
        self.params = ParamProtocol(
            world, index, self.mav, self._statustext, self.dropped, self.refused, firmware
        )
        self.targets = SetpointTargets(world, self.vehicle, self.dropped, self.refused)

    # --- incoming ------------------------------------------------------------------------------

    def handle(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """Act on one incoming message; returns the replies (possibly none)."""
        if isinstance(msg, mavlink.MAVLink_bad_data):
            self.dropped["bad frame"] += 1
            return []
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.sysid):
            self.dropped["other sysid"] += 1
            return []
        component = getattr(msg, "target_component", None)
        if target is not None and component not in (None, 0, AUTOPILOT_COMPID):
            self.dropped["other compid"] += 1
            return []
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is not None:
            return handler(self, msg)
        if kind.startswith("UNKNOWN"):
            self.dropped["unknown message id"] += 1
        elif kind == "HEARTBEAT":  # a ground station's heartbeat: no answer, but watched
            ap = self.vehicle.autopilot
            ap.heard_heartbeat(msg.get_srcSystem())
        else:
            self.dropped[f"unhandled {kind}"] += 1
        return []

    def _statustext(self, severity: int, text: str) -> mavlink.MAVLink_message:
        return self.mav.statustext_encode(severity, text.encode()[:50])

    def _ack(self, command: int, result: int) -> mavlink.MAVLink_message:
        return self.mav.command_ack_encode(command, result)

    def _command(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """COMMAND_LONG or COMMAND_INT, by its handler in _COMMANDS; UNSUPPORTED without one."""
        handler = _COMMANDS.get(msg.command)
        if handler is None:
            return [self._ack(msg.command, mavlink.MAV_RESULT_UNSUPPORTED)]
        return handler(self, msg, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4))

    # Each command's handler: (the message, its command, its params 1-4) -> the replies.

    def _arm_disarm(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        if p[0] not in (0.0, 1.0):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        ap = self.vehicle.autopilot
        force = p[1] == FORCE_DISARM_MAGIC
        return self._result(cmd, ap.arm() if p[0] == 1.0 else ap.disarm(force))

    def _takeoff(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        if msg.get_type() == "COMMAND_INT":
            if msg.frame != mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT:
                return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
            alt_m = msg.z
        else:
            alt_m = msg.param7
        if not math.isfinite(alt_m):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        return self._result(cmd, self.vehicle.autopilot.takeoff(alt_m))

    def _calibration(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        """The simulated sensors need no calibration, but never while armed."""
        if self.vehicle.autopilot.armed:
            return [self._ack(cmd, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]
        return [self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)]

    def _land(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        return self._result(cmd, self.vehicle.autopilot.set_mode(Mode.LAND))

    def _return_to_launch(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        return self._result(cmd, self.vehicle.autopilot.set_mode(Mode.RTL))

    def _set_mode_command(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        if not math.isfinite(p[0]):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        return self._set_mode(cmd, int(p[0]), p[1])

    def _change_speed(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        if not (p[0] in (0, 1, 2, 3) and math.isfinite(p[1])):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        if p[1] <= 0:  # ArduCopter changes no speed to 0 or below
            return [self._ack(cmd, mavlink.MAV_RESULT_FAILED)]
        return self._result(cmd, self.vehicle.autopilot.set_speed(int(p[0]), p[1]))

    def _reposition_command(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        if msg.get_type() != "COMMAND_INT":  # ArduCopter takes it as COMMAND_INT only
            return [self._ack(cmd, mavlink.MAV_RESULT_UNSUPPORTED)]
        return self._reposition(msg)

    def _mission_start(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        if p[0] != 0 or p[1] != 0:  # ArduCopter starts from the current item only
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        return self._result(cmd, self.vehicle.autopilot.start_mission())

    def _mission_current(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        seq = int(p[0]) if math.isfinite(p[0]) else -1
        if not 0 <= seq < self.mission.count:
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        self.vehicle.autopilot.mission.set_current(seq)
        current = self.build(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT)
        return [self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED), *current]

    def _capabilities(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        version = self.build(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        return [self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED), *version]

    def _message_interval(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        msg_id, interval_us = int(p[0]) if math.isfinite(p[0]) else -1, p[1]
        if msg_id not in BUILT or not math.isfinite(interval_us):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        self.streams.set_interval(msg_id, interval_us)
        return [self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)]

    def _request_message(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        if msg_id not in BUILT:
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        built = self.build(msg_id)
        if not built:
            # Known, but not available yet (HOME_POSITION before the first fix).
            return [self._ack(cmd, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]
        return [self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED), *built]

    def _failure(self, msg: mavlink.MAVLink_message, cmd: int, p: Params) -> Replies:
        return [self._ack(cmd, self._inject_failure(p[0], p[1], p[2]))]

    def _inject_failure(self, unit: float, kind: float, instance: float) -> int:
        """MAV_CMD_INJECT_FAILURE (MAVSDK's failure plugin), as the SIM_ parameters that
        make the same faults: the GPS off, wrong (a glitch of GPS_WRONG_DEG north) or OK
        again; a motor (instance N, or 0 for all) off or OK again."""
        sim = self.vehicle.sim
        if unit == mavlink.FAILURE_UNIT_SENSOR_GPS and instance in (0, 1):
            settings = {
                mavlink.FAILURE_TYPE_OK: {"SIM_GPS1_ENABLE": 1.0, "SIM_GPS1_GLTCH_X": 0.0},
                mavlink.FAILURE_TYPE_OFF: {"SIM_GPS1_ENABLE": 0.0},
                mavlink.FAILURE_TYPE_WRONG: {"SIM_GPS1_GLTCH_X": GPS_WRONG_DEG},
            }.get(int(kind))
        elif unit == mavlink.FAILURE_UNIT_SYSTEM_MOTOR and instance in range(MOTORS + 1):
            bits = (1 << MOTORS) - 1 if instance == 0 else 1 << (int(instance) - 1)
            mask = int(sim.SIM_ENGINE_FAIL)
            settings = {
                mavlink.FAILURE_TYPE_OK: {"SIM_ENGINE_FAIL": float(mask & ~bits)},
                mavlink.FAILURE_TYPE_OFF: {
                    "SIM_ENGINE_FAIL": float(mask | bits),
                    "SIM_ENGINE_MUL": 0.0,
                },
            }.get(int(kind))
        else:
            settings = None
        if settings is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        for name, value in settings.items():
            self.world.set_param(self.vehicle.index, name, value)
        return mavlink.MAV_RESULT_ACCEPTED

    def _reposition(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """MAV_CMD_DO_REPOSITION as ArduCopter: fly to x, y, z in GUIDED, switching to GUIDED
        only when param2 asks (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), and only for a vehicle
        that is flying. Speed and yaw are ignored, as ArduCopter ignores them; a NaN
        altitude keeps the current one."""
        cmd, ap = msg.command, self.vehicle.autopilot
        flags = int(msg.param2) if math.isfinite(msg.param2) and 0 <= msg.param2 < 2**24 else 0
        change_mode = flags & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if ap.mode != Mode.GUIDED and not change_mode:
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        alt, frame = msg.z, msg.frame
        if math.isnan(alt):  # MAVLink's "as it is"
            alt = -self.world.states[self.vehicle.index].pos_ned_m[2]
            frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        target = self.targets.local_of(frame, msg.x, msg.y, alt)
        if target is None or (msg.x == 0 and msg.y == 0):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        if not ap.armed or ap.landed:
            return self._result(cmd, "Reposition needs the vehicle flying (take off first)")
        if ap.mode != Mode.GUIDED:
            reason = self._gcs_set_mode(Mode.GUIDED)
            if reason is not None:
                return self._result(cmd, reason)
        return self._result(cmd, ap.set_position_target(target, None))

    def _result(self, cmd: int, reason: str | None) -> list[mavlink.MAVLink_message]:
        """ACCEPTED, or the refusal's reason as a STATUSTEXT and FAILED, as ArduCopter says."""
        if reason is None:
            return [self._ack(cmd, mavlink.MAV_RESULT_ACCEPTED)]
        self.refused[reason] += 1
        return [
            self._statustext(mavlink.MAV_SEVERITY_CRITICAL, reason),
            self._ack(cmd, mavlink.MAV_RESULT_FAILED),
        ]

    def _set_mode(
        self, cmd: int, base_mode: int, custom_mode: float
    ) -> list[mavlink.MAVLink_message]:
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or not math.isfinite(
            custom_mode
        ):
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        try:
            mode = Mode(int(custom_mode))
        except ValueError:
            return [self._ack(cmd, mavlink.MAV_RESULT_DENIED)]
        return self._result(cmd, self._gcs_set_mode(mode))

    def _gcs_set_mode(self, mode: Mode) -> str | None:
        """A mode change asked over MAVLink: refused, as ArduCopter refuses it, for a mode
        whose FLTMODE_GCSBLOCK bit is set."""
        bit = GCS_BLOCK_BITS.get(mode)
        if bit is not None and int(self.vehicle.params.FLTMODE_GCSBLOCK) >> bit & 1:
            return f"Mode change to {mode.name} denied, GCS entry disabled (FLTMODE_GCSBLOCK)"
        return self.vehicle.autopilot.set_mode(mode)

    def _set_mode_message(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        return self._set_mode(mavlink.MAV_CMD_DO_SET_MODE, msg.base_mode, msg.custom_mode)

    def _request_data_stream(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        group = STREAM_GROUPS.get(msg.req_stream_id)
        if group is None:
            self.dropped["unknown stream"] += 1
            return []
        for msg_id in group:
            if msg.start_stop and msg.req_message_rate > 0:
                self.streams.set_interval(msg_id, 1e6 / msg.req_message_rate)
            elif not msg.start_stop:
                self.streams.set_interval(msg_id, -1)
        return []

    # --- missions -------------------------------------------------------------------------------

    def _mission_message(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        return self.mission.handle(msg, self.world.time_s)

    def _mission_item(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """An item of an upload, or (current = 2) a ground station's "fly here" in GUIDED,
        or (current = 3) a new altitude for it, as ArduCopter takes them."""
        if msg.current not in (2, 3):
            return self.mission.handle(msg, self.world.time_s)
        ap = self.vehicle.autopilot
        item = item_of(msg)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.current == 3:  # a new altitude for the GUIDED target; always ACCEPTED
            height = altitude_above_home_m(item.frame, item.z, self.vehicle.origin)
            if ap.mode == Mode.GUIDED and height is not None and math.isfinite(height):
                n, e, _ = ap.pos_target_ned_m
                ap.set_position_target((n, e, -height), None)
            return [self.mav.mission_ack_encode(*peer, mavlink.MAV_MISSION_ACCEPTED, 0)]
        target = self.targets.local_of(item.frame, item.x, item.y, item.z)
        result = mavlink.MAV_MISSION_ERROR
        in_guided = target is not None and ap.mode == Mode.GUIDED
        if in_guided and ap.set_position_target(target, None) is None:
            result = mavlink.MAV_MISSION_ACCEPTED
        return [self.mav.mission_ack_encode(*peer, result, 0)]

    def _mission_set_current(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        if 0 <= msg.seq < self.mission.count:
            self.vehicle.autopilot.mission.set_current(msg.seq)
        return self.build(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT)

    def _flying_mission(self) -> bool:
        ap = self.vehicle.autopilot
        return ap.mode == Mode.AUTO and ap.armed and not ap.landed

    def _home(self) -> Item:
        """Mission item 0: home, where the vehicle started, as ArduPilot reports it."""
        o = self.vehicle.origin
        return Item(
            mavlink.MAV_FRAME_GLOBAL,
            mavlink.MAV_CMD_NAV_WAYPOINT,
            (0.0, 0.0, 0.0, 0.0),
            round(o.lat_deg * 1e7),
            round(o.lon_deg * 1e7),
            o.alt_m,
        )

    def _timesync(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """A request (tc1 = 0) is answered with this vehicle's clock in ns, ts1 echoed."""
        if msg.tc1 != 0:
            return []
        return [self.mav.timesync_encode(int(self.world.time_s * 1e9), msg.ts1)]

    def _param_message(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        return self.params.handle(msg)

    # --- outgoing ------------------------------------------------------------------------------

    @property
    def next_due_s(self) -> float:
        """No stream is due before this (simulated); 0 when a rate has just changed."""
        return self.streams.next_due_s

    def due(self, now_s: float) -> list[Spec]:
        """The stream messages due at ``now_s`` (simulated), and what the autopilot and the
        mission protocol have to say: texts, items reached, requests sent again. Each is a
        spec (message_spec.py): the streams are built as such, the rest converted."""
        ap = self.vehicle.autopilot
        said = self.mission.due(now_s)
        for severity, text in ap.messages + self.mission.texts:
            said.append(self._statustext(severity, text))
        ap.messages.clear()
        self.mission.texts.clear()
        for seq in ap.mission.reached:
            said.append(self.mav.mission_item_reached_encode(seq))
        ap.mission.reached.clear()
        out = [spec_of(msg) for msg in said]
        for msg_id in self.streams.due(now_s):
            built = self.telemetry.spec(msg_id)
            if built is not None:
                out.append(built)
        return out

    def build(self, msg_id: int) -> list[mavlink.MAVLink_message]:
        """Build one message by id; empty if it cannot be sent (yet)."""
        return self.telemetry.build(msg_id)

    def _companion_note(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """A companion's STATUSTEXT or NAMED_VALUE_FLOAT: ArduCopter writes the one into its
        log and routes the other on; neither is answered, nor a refusal."""
        return []


_COMMANDS: dict[int, Callable[[MavlinkVehicle, mavlink.MAVLink_message, int, Params], Replies]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: MavlinkVehicle._arm_disarm,
    mavlink.MAV_CMD_NAV_TAKEOFF: MavlinkVehicle._takeoff,
    mavlink.MAV_CMD_PREFLIGHT_CALIBRATION: MavlinkVehicle._calibration,
    mavlink.MAV_CMD_NAV_LAND: MavlinkVehicle._land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: MavlinkVehicle._return_to_launch,
    mavlink.MAV_CMD_DO_SET_MODE: MavlinkVehicle._set_mode_command,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: MavlinkVehicle._change_speed,
    mavlink.MAV_CMD_DO_REPOSITION: MavlinkVehicle._reposition_command,
    mavlink.MAV_CMD_MISSION_START: MavlinkVehicle._mission_start,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: MavlinkVehicle._mission_current,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: MavlinkVehicle._capabilities,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: MavlinkVehicle._message_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: MavlinkVehicle._request_message,
    mavlink.MAV_CMD_INJECT_FAILURE: MavlinkVehicle._failure,
}

_HANDLERS = {
    "COMMAND_LONG": MavlinkVehicle._command,
    "COMMAND_INT": MavlinkVehicle._command,
    "SET_MODE": MavlinkVehicle._set_mode_message,
    "SET_POSITION_TARGET_LOCAL_NED": lambda face, msg: face.targets.position_target(msg),
    "SET_POSITION_TARGET_GLOBAL_INT": lambda face, msg: face.targets.global_target(msg),
    "MISSION_ITEM_INT": MavlinkVehicle._mission_item,
    "MISSION_ITEM": MavlinkVehicle._mission_item,
    "MISSION_SET_CURRENT": MavlinkVehicle._mission_set_current,
    "TIMESYNC": MavlinkVehicle._timesync,
    **{kind: MavlinkVehicle._mission_message for kind in MISSION_HANDLED},
    "PARAM_REQUEST_LIST": MavlinkVehicle._param_message,
    "PARAM_REQUEST_READ": MavlinkVehicle._param_message,
    "PARAM_SET": MavlinkVehicle._param_message,
    "REQUEST_DATA_STREAM": MavlinkVehicle._request_data_stream,
    "STATUSTEXT": MavlinkVehicle._companion_note,
    "NAMED_VALUE_FLOAT": MavlinkVehicle._companion_note,
}
