"""The slave's check of what comes down the radio link: NaN where MAVLink gives it a meaning.

Each message is signed by a master's pymavlink link and decoded by the slave's, as on the
radio link, before the slave's own check reads it.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import VELOCITY_YAW_RATE_MASK
from mav_slave.config import load_slave
from mav_slave.relay import check

KEY = bytes(range(32))
NAN = math.nan


def _over_the_radio(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    config = load_slave()
    master = mavlink.MAVLink(
        None, srcSystem=config.link.master_sysid, srcComponent=config.link.master_compid
    )
    master.signing.secret_key, master.signing.sign_outgoing = KEY, True
    slave = mavlink.MAVLink(None)
    slave.signing.secret_key = KEY
    (decoded,) = slave.parse_buffer(msg.pack(master))
    assert decoded.get_signed()
    return decoded


def _command(command: int, *params: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_command_long_message(load_slave().link.sysid, 1, command, 0, *params)


def _velocity(vn_mps: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, load_slave().link.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_YAW_RATE_MASK,
        0, 0, 0, vn_mps, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


TAKEOFF, LAND = mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND
ARM, INTERVAL = mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL


@pytest.mark.parametrize(
    ("what", "msg", "reason"),
    [
        ("take-off, yaw NaN (keep the yaw)", _command(TAKEOFF, 0, 0, 0, NAN, 0, 0, 5), None),
        ("land, yaw NaN (keep the yaw)", _command(LAND, 0, 0, 0, NAN, 0, 0, 0), None),
        ("arm, reserved params NaN", _command(ARM, 1, 0, NAN, NAN, NAN, NAN, NAN), None),
        ("interval, reserved NaN", _command(INTERVAL, 26, 2e4, NAN, NAN, NAN, NAN, 0), None),
        ("take-off, NaN altitude", _command(TAKEOFF, 0, 0, 0, 0, 0, 0, NAN), "non-finite value"),
        (
            "take-off, infinite yaw",
            _command(TAKEOFF, 0, 0, 0, math.inf, 0, 0, 5),
            "non-finite value",
        ),
        ("arm, NaN arm flag", _command(ARM, NAN, 0, 0, 0, 0, 0, 0), "non-finite value"),
        ("interval, NaN interval", _command(INTERVAL, 26, NAN, 0, 0, 0, 0, 0), "non-finite value"),
        ("velocity NaN", _velocity(NAN), "non-finite value"),
        ("velocity 1 m/s", _velocity(1.0), None),
    ],
)
def test_nan_passes_only_where_mavlink_gives_it_a_meaning(what, msg, reason) -> None:
    assert check(_over_the_radio(msg), load_slave()) == reason, what


SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
ONLY_CLIMB = "only a climb speed within the limit"


@pytest.mark.parametrize(
    ("what", "msg", "reason"),
    [
        ("the take-off's climb speed", _command(SPEED, 2, 0.75, -1, 0, 0, 0, 0), None),
        ("a climb over the limit", _command(SPEED, 2, 3.0, -1, 0, 0, 0, 0), ONLY_CLIMB),
        ("a ground speed", _command(SPEED, 1, 3.0, -1, 0, 0, 0, 0), ONLY_CLIMB),
        ("a climb speed of 0", _command(SPEED, 2, 0.0, -1, 0, 0, 0, 0), ONLY_CLIMB),
    ],
)
def test_the_master_may_set_drone_2s_climb_speed_and_nothing_faster(what, msg, reason) -> None:
    assert check(_over_the_radio(msg), load_slave()) == reason, what
