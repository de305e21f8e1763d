"""Messages as specs (id and encoder arguments): the form the SITL hands its link process."""

from __future__ import annotations

import marshal

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.copter_params import load_parm
from flightsim.config.world_config import load_world
from flightsim.mavlink.mavlink_vehicle import MavlinkVehicle
from flightsim.mavlink.message_spec import message_of, spec_of
from flightsim.mavlink.telemetry import BUILT
from flightsim.world.world import World


@pytest.fixture(scope="module")
def face() -> MavlinkVehicle:
    world = World(load_world(), load_parm(), seed=0)
    world.run(world.config.gps.fix_delay_s + 1.0)  # after the fix, so every message builds
    return MavlinkVehicle(world, 0)


def _frame(msg: mavlink.MAVLink_message) -> bytes:
    return msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))


@pytest.mark.parametrize("msg_id", sorted(BUILT))
def test_every_telemetry_message_crosses_as_a_spec_and_packs_the_same(face, msg_id) -> None:
    spec = face.telemetry.spec(msg_id)
    msg = message_of(marshal.loads(marshal.dumps(spec)))
    assert msg.get_msgId() == msg_id
    assert _frame(message_of(spec_of(msg))) == _frame(msg)


def test_replies_with_strings_pack_the_same_after_the_round_trip(face) -> None:
    for msg in (
        face._statustext(mavlink.MAV_SEVERITY_WARNING, "Battery low"),
        face.params.value(0),
    ):
        again = message_of(marshal.loads(marshal.dumps(spec_of(msg))))
        assert _frame(again) == _frame(msg)
        assert again.to_dict() == msg.to_dict()


def _broken(world: World, index: int, vel_ned_mps: tuple[float, float, float]) -> None:
    """Vehicle ``index``'s last-read state as a launched airframe would leave it."""
    state = world.states[index]
    world.states[index] = state._replace(vel_ned_mps=vel_ned_mps)


def test_a_field_beyond_its_range_is_clamped_and_counted() -> None:
    """428 m/s north does not fit GLOBAL_POSITION_INT's cm/s (int16): the message is sent
    with the field at its type's limit, and the clamp counted."""
    world = World(load_world(), load_parm(), seed=0)
    world.run(world.config.gps.fix_delay_s + 1.0)
    face = MavlinkVehicle(world, 1)
    _broken(world, 1, (428.0, -428.0, 0.0))
    msg = message_of(face.telemetry.spec(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))
    assert (msg.vx, msg.vy) == (32767, -32768)
    _frame(msg)  # packs
    assert face.telemetry.clamped == {
        "GLOBAL_POSITION_INT.vx": 1,
        "GLOBAL_POSITION_INT.vy": 1,
    }


def test_a_message_whose_integer_field_would_be_nan_is_not_sent_and_counted() -> None:
    world = World(load_world(), load_parm(), seed=0)
    world.run(world.config.gps.fix_delay_s + 1.0)
    face = MavlinkVehicle(world, 1)
    _broken(world, 1, (float("nan"), 0.0, 0.0))
    assert face.telemetry.spec(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) is None
    assert face.telemetry.spec(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED) is not None  # floats
    assert face.telemetry.refused == {"GLOBAL_POSITION_INT": 1}
