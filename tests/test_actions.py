"""The action -> setpoint mapping (§II.B.1), and ``mav-master map``."""

from __future__ import annotations

import json
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import VELOCITY_YAW_RATE_MASK
from mav_master.cli import main
from mav_master.config import load_master
from mav_master.policy.actions import Action, setpoints, wheel_speeds

CONFIG = load_master().actions


@pytest.mark.parametrize(
    ("action", "left", "right", "yaw_sign"),
    [(Action.FORWARD, +1, +1, 0), (Action.RIGHT, +1, -1, +1), (Action.LEFT, -1, +1, -1)],
)
@pytest.mark.parametrize("heading_deg", [0.0, 90.0, -135.0])
def test_each_action_moves_the_wheels_as_the_paper_says(
    action: Action, left: int, right: int, yaw_sign: int, heading_deg: float
) -> None:
    speeds = wheel_speeds(action, CONFIG)
    assert math.copysign(1, speeds.left_mps) == left
    assert math.copysign(1, speeds.right_mps) == right
    assert (speeds.yaw_rate_rps > 0) - (speeds.yaw_rate_rps < 0) == yaw_sign
    h = math.radians(heading_deg)
    m1, m2 = setpoints(speeds, h, 1, 2)
    for msg, speed, sysid in ((m1, speeds.left_mps, 1), (m2, speeds.right_mps, 2)):
        assert (msg.target_system, msg.target_component) == (sysid, 1)
        assert msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
        assert msg.type_mask == VELOCITY_YAW_RATE_MASK
        # Only along the heading: forward or backward, never sideways, never up or down.
        assert msg.vx == pytest.approx(speed * math.cos(h))
        assert msg.vy == pytest.approx(speed * math.sin(h))
        assert msg.vz == 0.0
        assert msg.yaw_rate == pytest.approx(speeds.yaw_rate_rps)


def test_a_turn_spins_the_pair_by_turn_deg_per_period_about_its_midpoint() -> None:
    speeds = wheel_speeds(Action.RIGHT, CONFIG)
    turned_deg = math.degrees(speeds.yaw_rate_rps * CONFIG.period_s)
    assert turned_deg == pytest.approx(CONFIG.turn_deg)  # §III.A: about 10 degrees
    # The rims move at yaw rate x half the separation, in opposite directions.
    assert speeds.left_mps == pytest.approx(-speeds.right_mps)
    assert speeds.left_mps == pytest.approx(speeds.yaw_rate_rps * CONFIG.separation_m / 2)


def test_the_mask_is_velocity_and_yaw_rate_only() -> None:
    ignored = {
        "x": 1,
        "y": 2,
        "z": 4,
        "afx": 64,
        "afy": 128,
        "afz": 256,
        "yaw": 1024,
    }
    used = {"vx": 8, "vy": 16, "vz": 32, "yaw_rate": 2048}
    assert all(VELOCITY_YAW_RATE_MASK & bit for bit in ignored.values())
    assert not any(VELOCITY_YAW_RATE_MASK & bit for bit in used.values())


def test_map_prints_the_frames_each_drone_gets(capsys) -> None:
    assert main(["map", "--action", "left", "--heading-deg", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["action"] == "left"
    assert [m["target_system"] for m in out["messages"]] == [1, 2]
    decoder = mavlink.MAVLink(None)
    for m in out["messages"]:
        decoded = decoder.parse_buffer(bytes.fromhex(m["frame_hex"]))[0]
        assert decoded.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        assert decoded.get_srcSystem() == 1 and decoded.get_srcComponent() == 191
        assert decoded.vx == pytest.approx(m["vx"]) and decoded.yaw_rate == pytest.approx(
            m["yaw_rate"]
        )
    left, right = out["messages"]
    assert left["yaw_rate"] < 0 and left["vx"] < 0 < right["vx"]


def test_map_text_output_names_both_drones(capsys) -> None:
    assert main(["map", "--action", "forward"]) == 0
    text = capsys.readouterr().out
    assert "drone 1 (left, master)" in text and "drone 2 (right, slave)" in text
    assert "vx=+1.000" in text
