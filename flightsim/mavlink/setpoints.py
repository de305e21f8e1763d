"""A vehicle's position and velocity targets over MAVLink, as ArduCopter takes them in GUIDED:
checked (numbers, frame, type mask, what is absurd), turned into its local NED, and given to
its autopilot. What is dropped or refused is counted by reason."""

from __future__ import annotations

import math
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.mavlink.mission_protocol import altitude_above_home_m, local_ne_m, on_globe
from flightsim.world.world import Vehicle, World
from mav_common.geo import wrap_pi
from mav_common.protocol import (
    FORCE_SET,
    IGNORE_ACC,
    IGNORE_POS,
    IGNORE_VEL,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
)

MAX_TARGET_SPEED_MPS = 20.0  # a velocity target above this is absurd: refused
MAX_TARGET_RANGE_M = 10_000.0  # likewise for a position target
MAX_YAW_RATE_RPS = math.radians(360.0)
# SET_POSITION_TARGET_LOCAL_NED frames ArduCopter accepts in GUIDED.
_LOCAL_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)


class SetpointTargets:
    """The targets one vehicle of ``world`` is sent; ``dropped`` and ``refused`` count what
    was not taken (its MavlinkVehicle's counters)."""

    def __init__(
        self, world: World, vehicle: Vehicle, dropped: Counter[str], refused: Counter[str]
    ) -> None:
        self.world = world
        self.vehicle = vehicle
        self.dropped = dropped
        self.refused = refused

    def position_target(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """SET_POSITION_TARGET_LOCAL_NED, in LOCAL_NED or BODY_OFFSET_NED."""
        if msg.coordinate_frame not in _LOCAL_FRAMES:
            self.dropped["unsupported frame"] += 1
            return []
        if not self._valid(msg, (msg.x, msg.y, msg.z)):
            return []
        nav = self.world.states[self.vehicle.index]
        pos, vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        yaw = msg.yaw
        if msg.coordinate_frame == mavlink.MAV_FRAME_BODY_OFFSET_NED:
            c, s = math.cos(nav.yaw_rad), math.sin(nav.yaw_rad)
            pos = (
                nav.pos_ned_m[0] + c * pos[0] - s * pos[1],
                nav.pos_ned_m[1] + s * pos[0] + c * pos[1],
                nav.pos_ned_m[2] + pos[2],
            )
            vel = (c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2])
            yaw = wrap_pi(nav.yaw_rad + yaw)
        self._apply(msg.type_mask, pos, vel, yaw, msg.yaw_rate)
        return []

    def global_target(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """SET_POSITION_TARGET_GLOBAL_INT, in an absolute or relative-altitude frame (no
        terrain frames: this vehicle has no terrain data); ignored outside GUIDED, without
        an answer, as ArduCopter does."""
        use_pos = not msg.type_mask & IGNORE_POS
        pos = self.local_of(msg.coordinate_frame, msg.lat_int, msg.lon_int, msg.alt)
        if pos is None:
            self.dropped["unsupported frame"] += 1
            return []
        if not self._valid(msg, pos if use_pos else (0.0, 0.0, 0.0)):
            return []
        self._apply(msg.type_mask, pos, (msg.vx, msg.vy, msg.vz), msg.yaw, msg.yaw_rate)
        return []

    def _valid(self, msg: mavlink.MAVLink_message, pos: tuple[float, ...]) -> bool:
        """A target's numbers and type mask make sense (else it is dropped, and counted)."""
        values = (*pos, msg.vx, msg.vy, msg.vz, msg.yaw, msg.yaw_rate)
        mask = msg.type_mask
        if not all(math.isfinite(v) for v in values):
            self.dropped["non-finite setpoint"] += 1
            return False
        use_pos, use_vel = not mask & IGNORE_POS, not mask & IGNORE_VEL
        if (mask & IGNORE_ACC) != IGNORE_ACC or mask & FORCE_SET or not (use_pos or use_vel):
            self.dropped["unsupported type mask"] += 1
            return False
        if (
            math.hypot(msg.vx, msg.vy, msg.vz) > MAX_TARGET_SPEED_MPS
            or (use_pos and math.hypot(*pos) > MAX_TARGET_RANGE_M)
            or abs(msg.yaw_rate) > MAX_YAW_RATE_RPS
        ):
            self.dropped["absurd setpoint"] += 1
            return False
        return True

    def _apply(
        self,
        mask: int,
        pos_ned_m: tuple[float, float, float],
        vel_ned_mps: tuple[float, float, float],
        yaw_rad: float,
        yaw_rate_rps: float,
    ) -> None:
        ap = self.vehicle.autopilot
        yaw = None if mask & IGNORE_YAW else yaw_rad
        if not mask & IGNORE_POS:
            reason = ap.set_position_target(pos_ned_m, yaw)
        else:
            yaw_rate = 0.0 if mask & IGNORE_YAW_RATE else yaw_rate_rps
            reason = ap.set_velocity_target(vel_ned_mps, yaw_rate, yaw)
        if reason is not None:
            self.refused[reason] += 1

    def local_of(self, frame: int, lat_e7: int, lon_e7: int, alt: float):
        """A global position as the vehicle's local NED (m); None where there is none to fly
        to: a frame it cannot use (terrain: this vehicle has no terrain data), a place off
        the globe or beyond MAX_TARGET_RANGE_M, a height that is no number."""
        origin = self.vehicle.origin
        above_m = altitude_above_home_m(frame, alt, origin)
        if above_m is None or not math.isfinite(above_m) or not on_globe(lat_e7, lon_e7):
            return None
        n, e = local_ne_m(origin, lat_e7, lon_e7)
        if math.hypot(n, e, above_m) > MAX_TARGET_RANGE_M:
            return None
        return n, e, -above_m
