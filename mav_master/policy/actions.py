"""The paper's three actions as MAVLink setpoints for the two drones (§II.B.1).

The drones are the two wheels of a vehicle: each moves only forward or backward along the
pair's heading. *forward*: both forward. *turn right*: the left drone forward, the right one
backward; *turn left*: the mirror. A turn spins the pair about its midpoint by ``turn_deg`` in
one action period, and each drone yaws with it so that "forward" stays the pair's heading.

The result is what a real ArduCopter in GUIDED accepts: SET_POSITION_TARGET_LOCAL_NED with a
velocity + yaw-rate type mask in the LOCAL_NED frame.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import AUTOPILOT_COMPID, VELOCITY_YAW_RATE_MASK
from mav_master.config import ActionConfig


class Action(enum.IntEnum):
    FORWARD = 0
    RIGHT = 1
    LEFT = 2


# The pair's mirror image across its heading turns the other way.
MIRRORED = {Action.FORWARD: Action.FORWARD, Action.RIGHT: Action.LEFT, Action.LEFT: Action.RIGHT}


@dataclass(frozen=True)
class WheelSpeeds:
    """Forward (+) or backward (-) speed of each drone along the heading, and the yaw rate."""

    left_mps: float
    right_mps: float
    yaw_rate_rps: float


def wheel_speeds(action: Action, config: ActionConfig) -> WheelSpeeds:
    yaw_rate = math.radians(config.turn_deg) / config.period_s
    rim_mps = yaw_rate * config.separation_m / 2.0  # each drone's speed about the midpoint
    if action == Action.FORWARD:
        return WheelSpeeds(config.forward_speed_mps, config.forward_speed_mps, 0.0)
    if action == Action.RIGHT:  # clockwise seen from above: positive yaw rate in NED
        return WheelSpeeds(rim_mps, -rim_mps, yaw_rate)
    return WheelSpeeds(-rim_mps, rim_mps, -yaw_rate)


HOLD = WheelSpeeds(0.0, 0.0, 0.0)  # both drones hold where they are


NO_CORRECTION = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def setpoints(
    speeds: WheelSpeeds,
    heading_rad: float,
    left_sysid: int,
    right_sysid: int,
    time_boot_ms: int = 0,
    corrections_ned_mps: tuple[Sequence[float], Sequence[float]] = NO_CORRECTION,
) -> list[mavlink.MAVLink_set_position_target_local_ned_message]:
    """One SET_POSITION_TARGET_LOCAL_NED per drone, left (the master's) first, each velocity
    with its drone's correction added (mission/formation.py)."""
    cos_h, sin_h = math.cos(heading_rad), math.sin(heading_rad)
    wheels = ((left_sysid, speeds.left_mps), (right_sysid, speeds.right_mps))
    return [
        velocity_setpoint(
            sysid,
            (speed * cos_h + dn, speed * sin_h + de, dd),
            speeds.yaw_rate_rps,
            time_boot_ms,
        )
        for (sysid, speed), (dn, de, dd) in zip(wheels, corrections_ned_mps, strict=True)
    ]


def velocity_setpoint(
    sysid: int,
    vel_ned_mps: tuple[float, float, float],
    yaw_rate_rps: float = 0.0,
    time_boot_ms: int = 0,
) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """A velocity + yaw-rate SET_POSITION_TARGET_LOCAL_NED for drone ``sysid`` in GUIDED."""
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_boot_ms,
        sysid,
        AUTOPILOT_COMPID,
        mavlink.MAV_FRAME_LOCAL_NED,
        VELOCITY_YAW_RATE_MASK,
        0.0,
        0.0,
        0.0,
        *vel_ned_mps,
        0.0,
        0.0,
        0.0,
        0.0,
        yaw_rate_rps,
    )


class PeriodGrid:
    """The decision periods, on one grid: a period that begins late (the links read in
    batches, as a busy machine lets them) ends on time all the same, so that each action
    lasts ``period_s`` on average, as in training, instead of a batch longer each time. A
    period that begins a whole period late starts the grid afresh."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.end_s = -math.inf  # when the current period is due to end

    def begin(self, now_s: float) -> float:
        """A period begun at ``now_s``: its end."""
        start_s = self.end_s if now_s - self.period_s < self.end_s <= now_s + 1e-9 else now_s
        self.end_s = start_s + self.period_s
        return self.end_s
