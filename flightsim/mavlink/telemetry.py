"""What one simulated vehicle says of itself: each telemetry message, built on demand, as
ArduCopter fills it, and the default streams (mavlink_vehicle.py schedules them)."""

from __future__ import annotations

import math
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot.autopilot import Guided
from flightsim.autopilot.modes import CONTROLS_POSITION
from flightsim.mavlink.message_spec import Spec, fitted, message_of
from flightsim.mavlink.mission_protocol import MissionProtocol
from flightsim.physics.airframe import G_MPS2, AirframeState
from flightsim.world.world import Vehicle, World
from mav_common.firmware import Firmware
from mav_common.protocol import GPS_FIX_3D, Mode

# What a link hears before it asks for anything: ArduCopter's MAVn_ stream rates default to 0,
# and its heartbeat goes out on every link once a second regardless.
UNASKED_INTERVALS_S: dict[int, float] = {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0}
# Each stream's interval (s) when a link asks for it at its default rate (interval 0).
DEFAULT_INTERVALS_S: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_RAW_IMU: 0.1,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU: 0.1,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 0.25,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    mavlink.MAVLINK_MSG_ID_SIMSTATE: 0.1,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
}
ON_REQUEST_INTERVAL_S = 1.0  # a message with no default stream, at interval 0 ("default")

# REQUEST_DATA_STREAM groups (ArduPilot's SRx_ streams) and the messages they carry.
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: (
        mavlink.MAVLINK_MSG_ID_RAW_IMU,
        mavlink.MAVLINK_MSG_ID_SCALED_IMU,
    ),
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mavlink.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
    ),
    mavlink.MAV_DATA_STREAM_POSITION: (
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA1: (
        mavlink.MAVLINK_MSG_ID_ATTITUDE,
        mavlink.MAVLINK_MSG_ID_SIMSTATE,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: (mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (
        mavlink.MAVLINK_MSG_ID_HOME_POSITION,
        mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
        mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
        mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    ),
}
STREAM_GROUPS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    msg_id for group in STREAM_GROUPS.values() for msg_id in group
)

INT16_MAX = 32767
PWM_MIN, PWM_RANGE = 1000, 1000  # MOT_PWM_MIN and its span to MOT_PWM_MAX, ArduCopter's defaults
UINT16_MAX = 65535
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
)  # no FTP, fence, rally, terrain, flight termination or attitude targets
# SYS_STATUS sensors a copter reports, always present (ArduPilot's GCS_Copter).
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)
POSITION_CONTROL = (
    mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
)
# EKF_STATUS_REPORT flags of ArduPilot's EKF3 with a 3D fix, and without one.
EKF_GOOD = (
    mavlink.EKF_ATTITUDE
    | mavlink.EKF_VELOCITY_HORIZ
    | mavlink.EKF_VELOCITY_VERT
    | mavlink.EKF_POS_HORIZ_REL
    | mavlink.EKF_POS_HORIZ_ABS
    | mavlink.EKF_POS_VERT_ABS
    | mavlink.EKF_PRED_POS_HORIZ_REL
    | mavlink.EKF_PRED_POS_HORIZ_ABS
)
EKF_NO_GPS = (
    mavlink.EKF_ATTITUDE
    | mavlink.EKF_VELOCITY_VERT
    | mavlink.EKF_POS_VERT_ABS
    | mavlink.EKF_CONST_POS_MODE
)


def _int16(value: float) -> int:
    n = round(value)
    return INT16_MAX if n > INT16_MAX else -INT16_MAX if n < -INT16_MAX else n


class Telemetry:
    """Builds vehicle ``index``'s messages, each as the arguments of its pymavlink encoder
    (see message_spec.py); ``epoch_us`` is the Unix time (µs) at simulated time 0, for
    SYSTEM_TIME."""

    def __init__(
        self,
        world: World,
        index: int,
        mission: MissionProtocol,
        epoch_us: int,
        firmware: Firmware,
    ) -> None:
        self.world = world
        self.firmware = firmware
        self.vehicle: Vehicle = world.vehicles[index]
        self.sysid = index + 1
        self.mission = mission
        self.epoch_us = epoch_us
        self.refused: Counter[str] = Counter()  # messages not sent: a non-finite integer field
        self.clamped: Counter[str] = Counter()  # integer fields held to their type's range

    def spec(self, msg_id: int) -> Spec | None:
        """One message by id, as its encoder's arguments; None if it cannot be sent (yet),
        or if a value that goes into an integer field is not finite (counted in
        ``refused``). Integer fields beyond their range are clamped (``clamped``)."""
        builder = _BUILDERS.get(msg_id)
        if builder is None:
            return None
        try:
            args = builder(self)
        except (ValueError, OverflowError):  # int() of a NaN or an infinity
            self.refused[mavlink.mavlink_map[msg_id].msgname] += 1
            return None
        return None if args is None else fitted((msg_id, args), self.clamped)

    def build(self, msg_id: int) -> list[mavlink.MAVLink_message]:
        """One message by id; empty if it cannot be sent (yet)."""
        spec = self.spec(msg_id)
        return [] if spec is None else [message_of(spec)]

    def _time_boot_ms(self) -> int:
        # Whole microseconds first: a step's float sum (4.019999...) is not a millisecond early.
        return round(self.world.time_s * 1e6) // 1000

    def heartbeat(self) -> tuple:
        ap = self.vehicle.autopilot
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if ap.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        # As ArduCopter: CRITICAL in a failsafe, STANDBY on the ground, ACTIVE in flight.
        status = (
            mavlink.MAV_STATE_ACTIVE if ap.armed and not ap.landed else mavlink.MAV_STATE_STANDBY
        )
        if ap.failsafes.battery_low is not None:
            status = mavlink.MAV_STATE_CRITICAL
        return (
            mavlink.MAV_TYPE_QUADROTOR,
            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base,
            int(ap.mode),
            status,
        )

    def sys_status(self) -> tuple:
        """ArduCopter's sensor bits; the pre-arm check healthy only when arming would pass
        (or the vehicle is armed), as ArduPilot sets it."""
        ap = self.vehicle.autopilot
        enabled = SENSORS
        if ap.mode not in CONTROLS_POSITION:
            enabled &= ~POSITION_CONTROL
        if not ap.params.ARMING_CHECK:
            enabled &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        health = enabled
        if self.vehicle.gps_sample.fix_type < GPS_FIX_3D:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
        if ap.failsafes.battery_low is not None:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
        if not ap.armed and ap.prearm_failure() is not None:
            health &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        return (
            SENSORS,
            enabled,
            health,
            200,
            *self._pack_mv_ca(),
            self._remaining_percent(),
            0,
            0,
            0,
            0,
            0,
            0,
        )

    def _pack_mv_ca(self) -> tuple[int, int]:
        """The pack's voltage (mV) and current (cA), within their fields' ranges."""
        pack = self.vehicle.battery
        return min(round(pack.voltage_v * 1000), UINT16_MAX - 1), _int16(pack.current_a * 100)

    def _remaining_percent(self) -> int:
        """Of BATT_CAPACITY, from the charge used, as ArduPilot's monitor counts it."""
        capacity = self.vehicle.params.BATT_CAPACITY
        if capacity <= 0:
            return -1
        used = self.vehicle.battery.consumed_mah / capacity
        return max(0, min(100, round(100.0 * (1.0 - used))))

    def battery_status(self) -> tuple:
        """The pack as ArduPilot's analog monitor reports it: the pack voltage in the first
        cell field (no cell monitor), no temperature."""
        ap, pack = self.vehicle.autopilot, self.vehicle.battery
        millivolts, centiamps = self._pack_mv_ca()
        voltages = [millivolts] + [UINT16_MAX] * 9
        state = mavlink.MAV_BATTERY_CHARGE_STATE_OK
        if ap.failsafes.battery_low is not None:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        return (
            0,
            mavlink.MAV_BATTERY_FUNCTION_UNKNOWN,
            mavlink.MAV_BATTERY_TYPE_UNKNOWN,
            INT16_MAX,
            voltages,
            centiamps,
            round(pack.consumed_mah),
            round(pack.energy_j / 100.0),
            self._remaining_percent(),
            0,
            state,
            [0, 0, 0, 0],
            0,
            0,
        )

    def ekf_status_report(self) -> tuple:
        """The flags, and the variance ratios: the velocity's and horizontal position's are
        the EKF failsafe's (autopilot/failsafes.py), which grow without a fix; the position's
        is also EKF3's test of the last fix (autopilot/ekf3_gps.py), over 1 while it rejects a
        glitch, with EKF_GPS_GLITCHING set. Until EKF3 has set its origin (EKF_SETTLE_S), the
        flags are those without a fix."""
        ap = self.vehicle.autopilot
        fix = self.vehicle.gps_sample.fix_type >= GPS_FIX_3D and ap.ekf_gps.origin_set
        flags = EKF_GOOD if fix else EKF_NO_GPS
        if ap.ekf_gps.glitching:
            flags |= mavlink.EKF_GPS_GLITCHING
        grown = max(ap.failsafes.ekf_variance, 0.02)
        position = max(grown, math.sqrt(ap.ekf_gps.test_ratio))
        return (flags, grown, position, 0.02, 0.02, 0.0, 0.0)

    def servo_output_raw(self) -> tuple:
        """The four motors' outputs as ArduCopter's PWM (1000 stopped, 2000 full), motor 1
        first: what the autopilot commands, before SIM_ENGINE_MUL weakens a motor."""
        fdm = self.vehicle.airframe.fdm
        pwm = [round(PWM_MIN + PWM_RANGE * fdm[f"ap/motor-{n}-out"]) for n in range(1, 5)]
        return (int(self.world.time_s * 1e6) % 2**32, 0, *pwm, 0, 0, 0, 0)

    def system_time(self) -> tuple:
        return (self.epoch_us + int(self.world.time_s * 1e6), self._time_boot_ms())

    def mission_current(self) -> tuple:
        ap = self.vehicle.autopilot
        auto = ap.mission
        if not auto.has_items():
            state = mavlink.MISSION_STATE_NO_MISSION
        elif auto.finished:
            state = mavlink.MISSION_STATE_COMPLETE
        elif ap.mode == Mode.AUTO:
            state = mavlink.MISSION_STATE_ACTIVE
        elif auto.started:
            state = mavlink.MISSION_STATE_PAUSED
        else:
            state = mavlink.MISSION_STATE_NOT_STARTED
        total = max(self.mission.count - 1, 0)
        return (auto.current, total, state, int(ap.mode == Mode.AUTO))

    def extended_sys_state(self) -> tuple:
        ap = self.vehicle.autopilot
        if ap.landed:
            landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        elif ap.landing:
            landed = mavlink.MAV_LANDED_STATE_LANDING
        elif (ap.mode == Mode.GUIDED and ap.guided == Guided.TAKEOFF) or (
            ap.mode == Mode.AUTO and ap.mission.taking_off
        ):
            landed = mavlink.MAV_LANDED_STATE_TAKEOFF
        else:
            landed = mavlink.MAV_LANDED_STATE_IN_AIR
        return (mavlink.MAV_VTOL_STATE_UNDEFINED, landed)

    def autopilot_version(self) -> tuple:
        version = self.firmware.packed()
        return (
            CAPABILITIES,
            version,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            self.sysid,
            [0] * 18,
        )

    def gps_raw_int(self) -> tuple:
        g = self.vehicle.gps_sample
        vn, ve, _ = g.vel_ned_mps
        cog = math.degrees(math.atan2(ve, vn)) % 360.0
        return (
            int(g.time_s * 1e6),
            g.fix_type,
            int(round(g.lat_deg * 1e7)),
            int(round(g.lon_deg * 1e7)),
            int(round(g.alt_m * 1000)),
            int(g.hdop * 100),
            65535,
            int(math.hypot(vn, ve) * 100),
            int(cog * 100),
            g.satellites,
        )

    def _estimated_pos_ned_m(self, s: AirframeState) -> tuple[float, float, float]:
        """The autopilot's estimate of where ``s`` is: off by a reset to a glitched GPS."""
        on, oe = self.vehicle.autopilot.ekf_gps.offset_ne_m
        return s.pos_ned_m[0] + on, s.pos_ned_m[1] + oe, s.pos_ned_m[2]

    def global_position_int(self) -> tuple:
        s = self.world.states[self.vehicle.index]
        pos = self._estimated_pos_ned_m(s)
        lat, lon, alt = self.vehicle.origin.to_geodetic(*pos)
        vn, ve, vd = s.vel_ned_mps
        return (
            self._time_boot_ms(),
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(alt * 1000)),
            int(round(-pos[2] * 1000)),
            int(vn * 100),
            int(ve * 100),
            int(vd * 100),
            int(math.degrees(s.yaw_rad) % 360.0 * 100),
        )

    def local_position_ned(self) -> tuple:
        s = self.world.states[self.vehicle.index]
        return (self._time_boot_ms(), *self._estimated_pos_ned_m(s), *s.vel_ned_mps)

    def attitude(self) -> tuple:
        a = self.vehicle.attitude
        return (self._time_boot_ms(), a.roll_rad, a.pitch_rad, a.yaw_rad, *a.rates_frd_rps)

    def _imu_scaled(self) -> tuple[list[int], list[int]]:
        """mG and mrad/s, saturated at the int16 fields' range (a tumbling airframe on the
        ground can exceed 32 g for a step, and a real IMU clips too)."""
        imu = self.vehicle.imu_sample
        ax, ay, az = imu.accel_frd_mps2
        wx, wy, wz = imu.gyro_frd_rps
        accel_mg = [
            _int16(ax / G_MPS2 * 1000),
            _int16(ay / G_MPS2 * 1000),
            _int16(az / G_MPS2 * 1000),
        ]
        gyro_mrad = [_int16(wx * 1000), _int16(wy * 1000), _int16(wz * 1000)]
        return accel_mg, gyro_mrad

    def raw_imu(self) -> tuple:
        accel, gyro = self._imu_scaled()
        return (int(self.world.time_s * 1e6), *accel, *gyro, 0, 0, 0)

    def scaled_imu(self) -> tuple:
        accel, gyro = self._imu_scaled()
        return (self._time_boot_ms(), *accel, *gyro, 0, 0, 0)

    def vfr_hud(self) -> tuple:
        s = self.world.states[self.vehicle.index]
        speed = math.hypot(s.vel_ned_mps[0], s.vel_ned_mps[1])
        heading = int(math.degrees(s.yaw_rad) % 360.0)
        throttle = int(self.vehicle.autopilot.throttle * 100)
        alt = self.vehicle.origin.alt_m - s.pos_ned_m[2]
        return (speed, speed, heading, throttle, alt, -s.vel_ned_mps[2])

    def home_position(self) -> tuple | None:
        if self.vehicle.gps_sample.fix_type < GPS_FIX_3D:
            return None  # no home before the first 3D fix
        o = self.vehicle.origin
        return (
            int(round(o.lat_deg * 1e7)),
            int(round(o.lon_deg * 1e7)),
            int(round(o.alt_m * 1000)),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
        )

    def simstate(self) -> tuple:
        s = self.vehicle.airframe.state()
        lat, lon, _ = self.vehicle.origin.to_geodetic(*s.pos_ned_m)
        f = s.specific_force_frd_mps2
        return (
            s.roll_rad,
            s.pitch_rad,
            s.yaw_rad,
            *f,
            *s.rates_frd_rps,
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
        )


_BUILDERS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: Telemetry.heartbeat,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: Telemetry.sys_status,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: Telemetry.gps_raw_int,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: Telemetry.global_position_int,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: Telemetry.local_position_ned,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: Telemetry.attitude,
    mavlink.MAVLINK_MSG_ID_RAW_IMU: Telemetry.raw_imu,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU: Telemetry.scaled_imu,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: Telemetry.vfr_hud,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: Telemetry.home_position,
    mavlink.MAVLINK_MSG_ID_SIMSTATE: Telemetry.simstate,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: Telemetry.battery_status,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: Telemetry.ekf_status_report,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: Telemetry.servo_output_raw,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: Telemetry.system_time,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: Telemetry.mission_current,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: Telemetry.extended_sys_state,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: Telemetry.autopilot_version,
}
BUILT = frozenset(_BUILDERS)  # the messages REQUEST_MESSAGE and SET_MESSAGE_INTERVAL take
