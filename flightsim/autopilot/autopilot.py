"""The built-in autopilot of one vehicle, behaving as ArduCopter does for a companion computer.

Modes use Copter's numbers (modes.py says which it flies and what each needs). Arming runs
arming.py's pre-arm checks (the GPS fix, EKF3's origin, that the vehicle is on the ground and
the battery; SYS_STATUS reports the same). GUIDED takes off to an altitude and follows
position, velocity and velocity+yaw-rate targets; velocity targets older than GUID_TIMEOUT
(simulation time) are replaced by a stop. LAND descends and disarms once the land detector
(land_detector.py) fires. BRAKE and LOITER hold position. RTL and AUTO fly the legs
navigation.py gives them. The failsafes (battery, GCS, EKF) decide in failsafes.py, and the
autopilot does what they decide; a failsafe's LAND holds its height for
FAILSAFE_LAND_PAUSE_S first.

Navigation uses the vehicle's own local NED frame, whose origin is where it started on the
ground (ArduPilot's EKF origin). Its position estimate is the airframe's truth, moved by the
GPS glitch that EKF3's rules reset it to (ekf3_gps.py): a glitch is rejected until the retry
time, then reset to.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot.arming import ArmingChecks
from flightsim.autopilot.control import (
    G_MPS2,
    AttitudeController,
    Gains,
    PositionController,
    lean_angles,
)
from flightsim.autopilot.ekf3_gps import GpsFusion
from flightsim.autopilot.failsafes import Decision, Failsafes, VehicleState
from flightsim.autopilot.land_detector import LandDetector
from flightsim.autopilot.modes import (
    ARMABLE_MODES,
    LANDING_MODES,
    LEG_MODES,
    NEEDS_POSITION,
    SUPPORTED_MODES,
)
from flightsim.autopilot.navigation import AutoMission, NavItem, Rtl
from flightsim.config.copter_params import CopterParams
from flightsim.physics.airframe import AirframeState
from flightsim.physics.battery import Battery
from flightsim.physics.sensors import AttitudeSample
from mav_common.protocol import FAILSAFE_LAND_PAUSE_S, Mode

TAKEOFF_COMPLETE_M = 0.1  # within this of the take-off altitude, the take-off is complete
AUTO_TAKEOFF_WITHOUT_THROTTLE = 2  # AUTO_OPTIONS bit 1


class Guided(enum.Enum):
    TAKEOFF = "takeoff"
    POSITION = "position"
    VELOCITY = "velocity"


class Targets(NamedTuple):
    """One loop's targets; None where that axis is not position-controlled."""

    pos_ne_m: tuple[float, float] | None
    pos_d_m: float | None
    vel_ned_mps: tuple[float, float, float]
    yaw_rad: float | None
    yaw_rate_rps: float


class Output(NamedTuple):
    """What the autopilot sends to the rate loop and motors."""

    armed: bool
    throttle: float
    rate_targets_frd_rps: tuple[float, float, float]
    reset_integrators: bool


class Autopilot:
    """One vehicle's autopilot: its commands, each returning None when accepted and else the
    reason it refused, and its loop (``update``), which turns the mode's targets into the
    rate loop's."""

    def __init__(self, params: CopterParams) -> None:
        self.params = params
        self.gains = Gains.from_params(params)
        self.pos_ctrl = PositionController(self.gains)
        self.att_ctrl = AttitudeController(self.gains)
        self.mode = Mode.STABILIZE
        self.armed = False
        self.landed = True
        self.guided = Guided.POSITION
        self.pos_target_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.vel_target_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.yaw_target_rad: float | None = None
        self.yaw_rate_target_rps = 0.0
        self.last_velocity_target_s = 0.0
        self.landed_since_s: float | None = None
        self.land_detector = LandDetector()
        self.throttle = 0.0
        self.gps_fix_type = 0
        self.arming = ArmingChecks()
        self.nav: AirframeState | None = None
        self.time_s = 0.0
        self.speed_xy_mps: float | None = None  # DO_CHANGE_SPEED's, until the next mode
        self.rtl: Rtl | None = None
        self.mission = AutoMission(params, self.set_speed)
        self.battery: Battery | None = None
        self.landing = False  # descending to land (LAND, or the last leg of RTL or AUTO)
        self.messages: list[tuple[int, str]] = []  # (MAV_SEVERITY, text) for STATUSTEXT
        self.ekf_gps = GpsFusion(params.EK3_POS_I_GATE, params.EK3_POSNE_M_NSE, self.messages)
        self.failsafes = Failsafes()
        self.land_pause_until_s: float | None = None  # a failsafe's LAND descends from then

    def reload_params(self) -> None:
        """Re-derive the gains after a parameter changed."""
        self.gains = Gains.from_params(self.params)
        self.pos_ctrl.gains = self.gains
        self.att_ctrl.gains = self.gains
        self.ekf_gps.gate_hundredths = self.params.EK3_POS_I_GATE
        self.ekf_gps.noise_m = self.params.EK3_POSNE_M_NSE

    # --- commands: each returns None when accepted, else the reason it was refused ----------

    def prearm_failure(self) -> str | None:
        """Why the pre-arm checks fail now (arming.py; None: they pass)."""
        return self.arming.failure(
            self.params,
            self.gps_fix_type,
            self.ekf_gps.origin_set,
            self.landed,
            self.battery,
            self.failsafes.battery_low,
        )

    def arm(self) -> str | None:
        if self.armed:
            return None
        if self.mode not in ARMABLE_MODES:
            return f"Arm: Mode not armable ({self.mode.name})"
        reason = self.prearm_failure()
        if reason is not None:
            return f"Arm: {reason}"
        self.armed = True
        self.landed_since_s = self.time_s
        return None

    def disarm(self, force: bool = False) -> str | None:
        if not self.armed:
            return None
        if not self.landed and not force:
            return "Disarm: vehicle is flying (use force)"
        self.armed = False
        return None

    def set_mode(self, mode: Mode) -> str | None:
        if mode not in SUPPORTED_MODES:
            return f"Mode {mode.name} is not supported"
        if mode == Mode.STABILIZE and not self.landed:
            return "Mode STABILIZE needs RC input, which this vehicle has none of"
        if mode == self.mode:
            return None
        if mode in NEEDS_POSITION and self.armed and self.failsafes.ekf_active:
            return f"Mode change to {mode.name} failed: requires position"
        if mode == Mode.AUTO:
            reason = self._auto_refusal(mission_start=False)
            if reason is not None:
                return reason
        self._enter(mode)
        return None

    def start_mission(self) -> str | None:
        """MAV_CMD_MISSION_START: AUTO from the current item, taking off from the ground
        whatever AUTO_OPTIONS says (the command is the throttle raise)."""
        reason = self._auto_refusal(mission_start=True)
        if reason is None and self.mode != Mode.AUTO:
            self._enter(Mode.AUTO)
        return reason

    def heard_heartbeat(self, sysid: int) -> None:
        """A HEARTBEAT from ``sysid``: the GCS failsafe's, if it is MAV_GCS_SYSID's."""
        decision = self.failsafes.heard(sysid, self.params.MAV_GCS_SYSID, self.time_s)
        if decision is not None:
            self._carry_out([decision])

    def _carry_out(self, decisions: list[Decision]) -> None:
        """What the failsafes decided, in their order."""
        for decision in decisions:
            if decision.disarm:
                self.armed = False
            if decision.mode is not None:
                self.failsafe_mode(decision.mode)
            if decision.text is not None:
                self.messages.append(decision.text)

    def failsafe_mode(self, mode: Mode) -> None:
        """A failsafe's mode, entered whatever the mode was; its LAND pauses first."""
        if mode != self.mode:
            self._enter(mode)
        if mode == Mode.LAND:
            self.land_pause_until_s = self.time_s + FAILSAFE_LAND_PAUSE_S

    def _enter(self, mode: Mode) -> None:
        self.mode = mode
        self.land_pause_until_s = None
        self.speed_xy_mps = None
        self.reload_params()  # a new mode flies at the parameters' speeds, as ArduCopter's do
        self.landing = False
        if self.nav is not None:
            self._hold_here(self.nav)
            self.rtl = Rtl(self.params, self.nav.pos_ned_m) if mode == Mode.RTL else None
        if mode == Mode.AUTO:  # at WPNAV_SPEED until told otherwise
            self.mission.resume()

    def _auto_refusal(self, mission_start: bool) -> str | None:
        mission = self.mission
        if not mission.has_items():
            return "Mode AUTO needs a mission"
        if self.armed and self.landed:
            first = mission.first_nav()
            if first is None or first.command != mavlink.MAV_CMD_NAV_TAKEOFF:
                return "Auto: Missing Takeoff Cmd"
            takes_off = int(self.params.AUTO_OPTIONS) & AUTO_TAKEOFF_WITHOUT_THROTTLE
            if not (takes_off or mission_start):
                return "Auto: take-off needs AUTO_OPTIONS bit 1 or MISSION_START (no throttle)"
        return None

    def set_speed(self, kind: int, speed_mps: float) -> str | None:
        """MAV_CMD_DO_CHANGE_SPEED in GUIDED or AUTO: kind 0 or 1 the horizontal speed, 2 the
        climb and 3 the descent speed; a speed of 0 or less changes nothing (a mission item
        with -1 means "no change")."""
        if self.mode not in (Mode.GUIDED, Mode.AUTO):
            return f"Change speed: not in {self.mode.name}"
        if kind not in (0, 1, 2, 3):
            return f"Change speed: speed type {kind} is not supported"
        if speed_mps <= 0:
            return None
        if kind in (0, 1):
            self.speed_xy_mps = speed_mps
            self.mission.speed_mps = speed_mps
        else:
            field = "speed_up_mps" if kind == 2 else "speed_dn_mps"
            self.gains = dataclasses.replace(self.gains, **{field: speed_mps})
            self.pos_ctrl.gains = self.att_ctrl.gains = self.gains
        return None

    def load_mission(self, items: list[NavItem]) -> None:
        self.mission.load(items)

    def takeoff(self, alt_m: float) -> str | None:
        """GUIDED take-off to ``alt_m`` above the origin."""
        if self.mode != Mode.GUIDED:
            return "Takeoff needs GUIDED mode"
        if not self.armed:
            return "Takeoff needs the vehicle armed"
        if not self.landed:
            return "Takeoff refused: already flying"
        if not (0.5 <= alt_m <= 1000.0):
            return f"Takeoff altitude {alt_m:g} m is outside 0.5..1000 m"
        self._lift_off()
        self.guided = Guided.TAKEOFF
        nav = self._require_nav()
        self.pos_target_ned_m = (nav.pos_ned_m[0], nav.pos_ned_m[1], -alt_m)
        return None

    def _lift_off(self) -> None:
        nav = self._require_nav()
        self.landed = False
        self.land_detector.reset()
        self.landed_since_s = None
        self.yaw_target_rad = nav.yaw_rad
        self.pos_ctrl.reset(nav.vel_ned_mps)
        self.att_ctrl.reset(nav.yaw_rad)

    def start_airborne(self, nav: AirframeState) -> None:
        """Begin armed and flying in GUIDED, holding ``nav``'s position (a world that starts
        in the air)."""
        self.mode = Mode.GUIDED
        self.armed = True
        self.landed = False
        self.landed_since_s = None
        self.nav = nav
        self._hold_here(nav)
        self.pos_ctrl.reset(nav.vel_ned_mps)
        self.att_ctrl.reset(nav.yaw_rad)

    def set_position_target(
        self, pos_ned_m: tuple[float, float, float], yaw_rad: float | None
    ) -> str | None:
        reason = self._guided_flying()
        if reason:
            return reason
        self.guided = Guided.POSITION
        self.pos_target_ned_m = pos_ned_m
        self.vel_target_ned_mps = (0.0, 0.0, 0.0)
        self.yaw_target_rad = yaw_rad
        self.yaw_rate_target_rps = 0.0
        return None

    def set_velocity_target(
        self,
        vel_ned_mps: tuple[float, float, float],
        yaw_rate_rps: float = 0.0,
        yaw_rad: float | None = None,
    ) -> str | None:
        reason = self._guided_flying()
        if reason:
            return reason
        self.guided = Guided.VELOCITY
        self.vel_target_ned_mps = vel_ned_mps
        self.yaw_rate_target_rps = yaw_rate_rps
        self.yaw_target_rad = yaw_rad
        self.last_velocity_target_s = self.time_s
        return None

    def _guided_flying(self) -> str | None:
        if self.mode != Mode.GUIDED:
            return f"Targets need GUIDED mode, not {self.mode.name}"
        if not self.armed or self.landed:
            return "Targets need the vehicle flying (take off first)"
        return None

    def _require_nav(self) -> AirframeState:
        if self.nav is None:
            raise RuntimeError("autopilot has no navigation state yet")
        return self.nav

    def _hold_here(self, nav: AirframeState) -> None:
        self.guided = Guided.POSITION
        self.pos_target_ned_m = nav.pos_ned_m
        self.vel_target_ned_mps = (0.0, 0.0, 0.0)
        self.yaw_target_rad = None
        self.yaw_rate_target_rps = 0.0

    def fuse_gps(self, time_s: float, fix_error_ne_m: tuple[float, float]) -> None:
        """A 3D fix ``fix_error_ne_m`` (north, east) off the truth, tested and fused as EKF3
        does (ekf3_gps.py); a reset to it moves the position targets by the same step."""
        step = self.ekf_gps.fuse(time_s, fix_error_ne_m)
        if step is not None:
            pn, pe, pd = self.pos_target_ned_m
            self.pos_target_ned_m = (pn + step[0], pe + step[1], pd)

    # --- the loop -----------------------------------------------------------------------------

    def update(
        self,
        time_s: float,
        dt_s: float,
        nav: AirframeState,
        attitude: AttitudeSample,
        fix_type: int,
        battery: Battery | None = None,
    ) -> Output:
        self.time_s = time_s
        on, oe = self.ekf_gps.offset_ne_m
        if on or oe:  # the estimate: the truth, off by a reset to a glitched GPS
            p = nav.pos_ned_m
            nav = nav._replace(pos_ned_m=(p[0] + on, p[1] + oe, p[2]))
        self.nav = nav
        self.gps_fix_type = fix_type
        if not self.ekf_gps.origin_set:
            self.ekf_gps.settle(time_s, fix_type)
        self.battery = battery
        if time_s >= self.failsafes.next_check_s:
            vehicle = VehicleState(
                time_s, self.params, self.armed, self.landed, self.mode, battery, fix_type
            )
            self._carry_out(self.failsafes.check(vehicle))
        if not self.armed:
            self.landed = True
            self.throttle = 0.0
            reminder = self.arming.reminder(time_s, self.prearm_failure)
            if reminder is not None:
                self.messages.append((mavlink.MAV_SEVERITY_CRITICAL, reminder))
            return Output(False, 0.0, (0.0, 0.0, 0.0), True)
        if self.landed and self.mode == Mode.AUTO:
            leg = self.mission.leg(time_s, nav.pos_ned_m, landed=True)
            if leg is not None and leg.pos_ned_m is not None:
                self._lift_off()  # the mission's take-off
        if self.landed:
            self._auto_disarm(time_s)
            self.throttle = self.params.MOT_SPIN_ARM
            return Output(self.armed, self.throttle, (0.0, 0.0, 0.0), True)

        t = self._targets(time_s, nav)
        pn, pe, pd = nav.pos_ned_m
        vn, ve, vd = nav.vel_ned_mps
        roll, pitch, yaw = attitude.roll_rad, attitude.pitch_rad, attitude.yaw_rad
        vel_t = t.vel_ned_mps
        accel_ne = self.pos_ctrl.update_xy(dt_s, (pn, pe), (vn, ve), t.pos_ne_m, vel_t[0], vel_t[1])
        roll_t, pitch_t = lean_angles(accel_ne, yaw, self.gains.angle_max_rad)
        # Vertical acceleration, NED, from the specific force rotated into the earth frame.
        f = nav.specific_force_frd_mps2
        sr, cr = math.sin(nav.roll_rad), math.cos(nav.roll_rad)
        sp, cp = math.sin(nav.pitch_rad), math.cos(nav.pitch_rad)
        accel_d = -sp * f[0] + sr * cp * f[1] + cr * cp * f[2] + G_MPS2
        self.throttle = self.pos_ctrl.update_z(dt_s, pd, vd, accel_d, t.pos_d_m, vel_t[2], cr * cp)
        rates = self.att_ctrl.update(
            dt_s, (roll, pitch, yaw), roll_t, pitch_t, t.yaw_rate_rps, t.yaw_rad
        )
        if t.pos_d_m is None:
            self._detect_landing(time_s, nav, accel_d)
        if self.landed:
            return Output(self.armed, self.params.MOT_SPIN_ARM, (0.0, 0.0, 0.0), True)
        return tuple.__new__(Output, (True, self.throttle, rates, False))  # as in Airframe.state

    def _targets(self, time_s: float, nav: AirframeState) -> Targets:
        zero = (0.0, 0.0, 0.0)
        mode = self.mode
        if mode == Mode.GUIDED:  # first, as the mode a companion flies in
            self._use_speed(self.speed_xy_mps)
            guided = self.guided
            if guided == Guided.VELOCITY:
                if time_s - self.last_velocity_target_s > self.params.GUID_TIMEOUT:
                    return Targets(None, None, zero, None, 0.0)
                return tuple.__new__(
                    Targets,
                    (
                        None,
                        None,
                        self.vel_target_ned_mps,
                        self.yaw_target_rad,
                        self.yaw_rate_target_rps,
                    ),
                )
            if guided == Guided.TAKEOFF and (
                nav.pos_ned_m[2] <= self.pos_target_ned_m[2] + TAKEOFF_COMPLETE_M
            ):
                self.guided = Guided.POSITION
        elif mode in LEG_MODES:
            if mode == Mode.RTL:
                leg = self.rtl.leg(time_s, nav.pos_ned_m) if self.rtl else None
            else:
                leg = self.mission.leg(time_s, nav.pos_ned_m, landed=False)
            if leg is not None and leg.pos_ned_m is None:
                return self._land_targets(nav, leg.land_ne_m)
            self.landing = False
            if leg is not None:  # else: the mission is done, hold where it ended
                self.pos_target_ned_m = leg.pos_ned_m
                self._use_speed(leg.speed_mps)
        elif mode == Mode.LAND:
            pause_until_s = self.land_pause_until_s
            if pause_until_s is None or time_s >= pause_until_s:
                return self._land_targets(nav)
        pt = self.pos_target_ned_m
        return tuple.__new__(Targets, ((pt[0], pt[1]), pt[2], zero, self.yaw_target_rad, 0.0))

    def _land_targets(
        self, nav: AirframeState, onto_ne_m: tuple[float, float] | None = None
    ) -> Targets:
        """Hold north/east over ``onto_ne_m``, or where the landing began; descend at the
        landing speed."""
        if not self.landing:
            self.landing = True
            if onto_ne_m is not None:
                self.pos_target_ned_m = (*onto_ne_m, nav.pos_ned_m[2])
            elif self.mode != Mode.LAND:  # LAND holds where the mode began
                self.pos_target_ned_m = nav.pos_ned_m
        pt = self.pos_target_ned_m
        p = self.params
        height_m = -nav.pos_ned_m[2]
        high = p.LAND_SPEED_HIGH if p.LAND_SPEED_HIGH > 0 else p.WPNAV_SPEED_DN
        speed = (high if height_m * 100.0 > p.LAND_ALT_LOW else p.LAND_SPEED) / 100.0
        return Targets((pt[0], pt[1]), None, (0.0, 0.0, speed), self.yaw_target_rad, 0.0)

    def _use_speed(self, speed_mps: float | None) -> None:
        """Fly position targets at ``speed_mps`` (None: WPNAV_SPEED)."""
        speed = self.gains.speed_xy_mps if speed_mps is None else speed_mps
        if self.pos_ctrl.gains.speed_xy_mps != speed:
            self.pos_ctrl.gains = dataclasses.replace(self.gains, speed_xy_mps=speed)

    def _detect_landing(self, time_s: float, nav: AirframeState, accel_d: float) -> None:
        """On touching down: landed, and disarmed in a landing mode that was landing."""
        touched = self.land_detector.landed(
            time_s, self.throttle, self.gains.throttle_min, nav.vel_ned_mps[2], accel_d
        )
        if touched:
            self.landed = True
            self.landed_since_s = time_s
            if self.mode in LANDING_MODES and self.landing:
                self.armed = False
                self.landing = False
                if self.mode == Mode.AUTO:
                    self.mission.landed()

    def _auto_disarm(self, time_s: float) -> None:
        delay = self.params.DISARM_DELAY
        if delay > 0 and self.landed_since_s is not None and time_s - self.landed_since_s >= delay:
            self.armed = False
