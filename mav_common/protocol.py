"""MAVLink as this project speaks it: ids, Copter modes, type masks and frame packing.

Everything here comes from pymavlink's ardupilotmega dialect where the dialect defines it, so
the simulator, the master and the slave agree with each other and with ArduPilot.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Iterator, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
READ_ROUNDS = 100  # the most messages ``read_in_turn`` takes from each link in one call
GPS_FIX_3D = mavlink.GPS_FIX_TYPE_3D_FIX
GPS_FIX_NONE = mavlink.GPS_FIX_TYPE_NO_FIX
# A failsafe's LAND holds its height this long before it descends (ArduCopter's
# set_mode_land_with_pause, LAND_WITH_DELAY_MS): what a companion times its drone's landing by.
FAILSAFE_LAND_PAUSE_S = 4.0

# ArduCopter's flight-mode numbers (HEARTBEAT custom_mode), named as pymavlink names them.
Mode = enum.IntEnum(
    "Mode",
    {
        entry.name.removeprefix("COPTER_MODE_"): value
        for value, entry in mavlink.enums["COPTER_MODE"].items()
        if entry.name != "COPTER_MODE_ENUM_END"
    },
)

# SET_POSITION_TARGET_* type-mask bits, by group.
IGNORE_POS = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
IGNORE_VEL = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
IGNORE_ACC = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
FORCE_SET = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
IGNORE_YAW_RATE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
# Use vx, vy, vz and yaw_rate; ignore position, acceleration and yaw.
VELOCITY_YAW_RATE_MASK = IGNORE_POS | IGNORE_ACC | IGNORE_YAW


def pack_frame(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    """Encode ``msg`` with ``mav``'s ids and sequence number, and advance the sequence."""
    frame = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return frame


def home_of(msg: mavlink.MAVLink_message) -> tuple[float, float, float]:
    """HOME_POSITION as (lat deg, lon deg, alt m AMSL)."""
    return msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3


def mode_params(mode: Mode) -> tuple[float, float]:
    """MAV_CMD_DO_SET_MODE's param1 and param2 for a Copter mode."""
    return mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode)


def set_mode(sysid: int, mode: Mode) -> mavlink.MAVLink_command_long_message:
    """MAV_CMD_DO_SET_MODE to a Copter mode, for ``sysid``'s autopilot."""
    return command_long(sysid, mavlink.MAV_CMD_DO_SET_MODE, *mode_params(mode))


def command_long(
    sysid: int, command: int, *params: float, confirmation: int = 0
) -> mavlink.MAVLink_command_long_message:
    """COMMAND_LONG to ``sysid``'s autopilot; missing params are 0. A re-send of an unanswered
    command counts up ``confirmation``, as the MAVLink command protocol asks."""
    padded = [float(p) for p in params] + [0.0] * (7 - len(params))
    return mavlink.MAVLink_command_long_message(
        sysid, AUTOPILOT_COMPID, command, min(confirmation, 255), *padded
    )


def timesync_answer(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_timesync_message | None:
    """A companion's answer to its autopilot's TIMESYNC request (tc1 = 0): tc1 its own clock
    in ns, ts1 echoed. Answering tells the autopilot that everything it sent before the
    request has been read; a SITL waits for the clients that answer (flightsim/sitl/pacing.py).
    None for anything else."""
    if msg.get_type() != "TIMESYNC" or msg.tc1 != 0:
        return None
    return mavlink.MAVLink_timesync_message(time.monotonic_ns(), msg.ts1)


def read_in_turn(
    readers: Sequence[Callable[[], mavlink.MAVLink_message | None]], rounds: int = READ_ROUNDS
) -> Iterator[tuple[int, mavlink.MAVLink_message]]:
    """The messages waiting on several links (each a ``recv_msg``), with the index of their
    reader: one from each link in turn, until all are read or ``rounds`` rounds have passed.
    A link that is never empty (an autopilot whose world goes on as soon as its TIMESYNC is
    answered) neither leaves the others unread nor keeps the caller from its other work."""
    waiting = list(range(len(readers)))
    for _ in range(rounds):
        for index in list(waiting):
            msg = readers[index]()
            if msg is None:
                waiting.remove(index)
            else:
                yield index, msg
        if not waiting:
            return
