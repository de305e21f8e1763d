"""ArduPilot SITL's SIM_ parameters and MAV_CMD_INJECT_FAILURE make their faults, and the
autopilot's GCS and EKF failsafes answer them as ArduCopter's do: each flown in the world,
through the vehicle's MAVLink face, on simulated time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.mavlink.mavlink_vehicle import MavlinkVehicle
from flightsim.mavlink.message_spec import message_of
from flightsim.world.world import World
from mav_common.protocol import FAILSAFE_LAND_PAUSE_S, Mode

HOVER_M = 5.0


@pytest.fixture
def hovering(world_config, copter_params) -> World:
    """Both drones hovering at 5 m in GUIDED, the object between them."""
    return World(world_config, copter_params, seed=2, airborne_alt_m=HOVER_M)


def _set(face: MavlinkVehicle, name: str, value: float) -> mavlink.MAVLink_param_value_message:
    replies = face.handle(
        mavlink.MAVLink_param_set_message(
            face.sysid, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
        )
    )
    return replies[-1]


def _said(face: MavlinkVehicle, world: World) -> list[str]:
    """The STATUSTEXTs the vehicle has to send now."""
    messages = [message_of(spec) for spec in face.due(world.time_s)]
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def test_sim_gps1_enable_0_loses_the_fix_and_the_ekf_failsafe_lands_after_a_pause(
    hovering,
) -> None:
    world = hovering
    face = MavlinkVehicle(world, 1)
    ap = world.vehicles[1].autopilot
    world.run(4.0)  # past the first fix
    assert _set(face, "SIM_GPS1_ENABLE", 0.0).param_value == 0.0
    world.run(0.5)
    assert (
        world.vehicles[1].gps_sample.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX
        and world.vehicles[1].gps_sample.satellites == 3
    )
    texts: list[str] = []
    while ap.mode == Mode.GUIDED and world.time_s < 20.0:
        world.run(0.1)
        texts += _said(face, world)
    # The variance ratio reaches FS_EKF_THRESH (0.8) 4 s after the fix, and trips a second on.
    assert ap.mode == Mode.LAND and 8.5 <= world.time_s <= 10.0, world.time_s
    assert texts[:2] == ["EKF variance", "EKF Failsafe: changed to LAND Mode"]
    started_s, height_m = world.time_s, -world.states[1].pos_ned_m[2]
    world.run(FAILSAFE_LAND_PAUSE_S - 0.5)  # the pause: holding its height
    assert abs(-world.states[1].pos_ned_m[2] - height_m) < 0.2
    world.run(3.0)
    assert -world.states[1].pos_ned_m[2] < height_m - 0.8  # descending after it
    refused = face.handle(
        mavlink.MAVLink_command_long_message(
            2, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0
        )
    )
    assert refused[-1].result == mavlink.MAV_RESULT_FAILED  # GUIDED needs a position
    assert world.time_s - started_s > FAILSAFE_LAND_PAUSE_S


def test_the_gcs_failsafe_lands_once_its_gcs_falls_silent_and_clears_when_heard(hovering) -> None:
    world = hovering
    face = MavlinkVehicle(world, 1)
    ap = world.vehicles[1].autopilot
    for name, value in (("FS_GCS_ENABLE", 5.0), ("FS_GCS_TIMEOUT", 4.0), ("MAV_GCS_SYSID", 2.0)):
        assert _set(face, name, value).param_value == value
    heartbeat = mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    heartbeat.pack(mavlink.MAVLink(None, srcSystem=2, srcComponent=191))  # the companion's
    other = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    other.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))  # a ground station's
    for _ in range(3):
        face.handle(heartbeat)
        world.run(1.0)
    silent_from_s = world.time_s - 1.0
    texts: list[str] = []
    while ap.mode == Mode.GUIDED and world.time_s < 15.0:
        face.handle(other)  # a ground station's heartbeat is not this GCS's
        world.run(0.1)
        texts += _said(face, world)
    assert ap.mode == Mode.LAND and texts == ["GCS Failsafe"]
    assert 4.0 <= world.time_s - silent_from_s <= 4.3
    face.handle(heartbeat)
    world.run(0.2)
    assert _said(face, world) == ["GCS Failsafe Cleared"] and ap.mode == Mode.LAND


def test_a_motor_at_60_percent_shows_in_servo_output_raw_and_the_pair_still_hovers(
    hovering,
) -> None:
    world = hovering
    face = MavlinkVehicle(world, 1)
    world.run(2.0)
    _set(face, "SIM_ENGINE_FAIL", 1.0)
    _set(face, "SIM_ENGINE_MUL", 0.6)
    world.run(5.0)
    (servo,) = face.build(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
    others = (servo.servo2_raw + servo.servo3_raw + servo.servo4_raw) / 3
    assert servo.servo1_raw - others > 250, servo  # motor 1 works harder for the same thrust
    assert abs(-world.states[1].pos_ned_m[2] - HOVER_M) < 0.3
    assert world.payload.state == "attached"


def test_inject_failure_turns_the_gps_off_and_on_and_refuses_what_it_cannot(hovering) -> None:
    world = hovering
    face = MavlinkVehicle(world, 0)
    world.run(4.0)  # past the first fix

    def inject(unit: int, kind: int, instance: int = 0) -> int:
        cmd = mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_INJECT_FAILURE, 0, unit, kind, instance, 0, 0, 0, 0
        )
        return face.handle(cmd)[-1].result

    assert inject(mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_OFF) == 0
    world.run(0.5)
    assert world.vehicles[0].gps_sample.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX
    assert inject(mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_OK) == 0
    world.run(0.5)
    assert world.vehicles[0].gps_sample.fix_type == 3
    assert inject(mavlink.FAILURE_UNIT_SYSTEM_BATTERY, mavlink.FAILURE_TYPE_OFF) == (
        mavlink.MAV_RESULT_UNSUPPORTED
    )
    assert inject(mavlink.FAILURE_UNIT_SYSTEM_MOTOR, mavlink.FAILURE_TYPE_OFF, 9) == (
        mavlink.MAV_RESULT_UNSUPPORTED
    )


def test_the_battery_and_wind_parameters_act_on_the_world(hovering) -> None:
    world = hovering
    face = MavlinkVehicle(world, 0)
    _set(face, "SIM_BATT_VOLTAGE", 10.2)
    world.run(0.5)
    assert world.vehicles[0].battery.voltage_v == pytest.approx(10.2, abs=0.4)  # with the sag
    _set(face, "SIM_WIND_SPD", 5.0)
    _set(face, "SIM_WIND_DIR", 270.0)  # from the west: the air moves east
    world.run(0.5)
    air_n, air_e, _ = world.vehicles[0].airframe.air_velocity_ned_mps()
    assert air_e == pytest.approx(5.0, abs=0.01) and abs(air_n) < 0.01
    refused = _set(face, "SIM_ENGINE_MUL", 1.5)
    assert refused.param_value == 0.0 and math.isfinite(refused.param_value)
