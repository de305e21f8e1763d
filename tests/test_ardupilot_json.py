"""flightsim's world as ArduPilot's JSON physics, against a fake of the firmware's side that
speaks the documented protocol (libraries/SITL/examples/JSON/readme.md): servo packets in,
one JSON line out per frame, in lockstep over real UDP sockets."""

from __future__ import annotations

import json
import socket
import struct
import threading

import pytest
from processes import INSTANCE

from flightsim.sitl.ardupilot_json import (
    JSON_PORT,
    SERVO_16,
    SERVO_32,
    JsonPhysics,
    ServoPacketError,
    parse_servo,
)
from flightsim.world.world import World

BRIDGE_INSTANCE = 40 + INSTANCE  # this worker's own, clear of every SITL the suite runs
WALL_S = 10.0  # a bridge that stopped answering, not a slow one


def servo(count: int, pwm: list[int], rate_hz: int = 400, magic: int = SERVO_16[0]) -> bytes:
    layout = SERVO_16[1] if magic == SERVO_16[0] else SERVO_32[1]
    channels = layout.size // 2 - 4
    return layout.pack(magic, rate_hz, count, *(pwm + [0] * (channels - len(pwm))))


class FakeFirmware:
    """One ArduCopter instance's end of the interface: it sends a frame, and reads the state."""

    def __init__(self, index: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(WALL_S)
        self.to = ("127.0.0.1", JSON_PORT + 10 * (BRIDGE_INSTANCE + index))

    def send(self, packet: bytes) -> None:
        self.sock.sendto(packet, self.to)

    def state(self) -> dict:
        data = self.sock.recv(65535)
        assert data.startswith(b"\n") and data.endswith(b"\n") and b" " not in data
        return json.loads(data)

    def nothing_waiting(self) -> bool:
        self.sock.settimeout(0.0)
        try:
            self.sock.recv(65535)
        except BlockingIOError:
            return True
        finally:
            self.sock.settimeout(WALL_S)
        return False


@pytest.fixture
def bridge(world_config, copter_params):
    world = World(world_config, copter_params)
    physics = JsonPhysics(world, BRIDGE_INSTANCE)
    thread = threading.Thread(target=physics.run, daemon=True)
    thread.start()
    fakes = [FakeFirmware(0), FakeFirmware(1)]
    yield physics, fakes
    physics.stop()
    thread.join(WALL_S)
    physics.close()
    world.close()
    for fake in fakes:
        fake.sock.close()


def _frame(fakes: list[FakeFirmware], count: int, pwm: list[list[int]]) -> list[dict]:
    for fake, outputs in zip(fakes, pwm, strict=True):
        fake.send(servo(count, outputs))
    return [fake.state() for fake in fakes]


def test_servo_packets_parse_and_malformed_ones_say_why() -> None:
    frame = parse_servo(servo(7, [1000, 1500, 2000, 2500], rate_hz=1200))
    assert (frame.frame_rate_hz, frame.frame_count) == (1200, 7)
    assert frame.motor_outputs() == (0.0, 0.5, 1.0, 1.0)
    assert parse_servo(servo(1, [1200], magic=SERVO_32[0])).motor_outputs()[0] == 0.2
    for bad, why in (
        (b"\x1a", "too short"),
        (struct.pack("<HHI", 1234, 400, 1), "magic 1234"),
        (servo(1, [1500])[:-2], "which takes"),
        (servo(1, [1500], rate_hz=0), "frame rate of 0"),
    ):
        with pytest.raises(ServoPacketError, match=why):
            parse_servo(bad)


def test_the_state_on_the_ground_is_in_the_documented_units_and_frames(bridge) -> None:
    """At rest on the ground, motors stopped: the timestamp in seconds, a frame (at the
    firmware's 400 Hz here) at a time, the world stepped as far; the specific force up at
    1 g in the body frame (FRD: z negative), no rotation, the position NED from the
    vehicle's home (on its gear, above it), yaw the pair's heading."""
    physics, fakes = bridge
    for count in range(1, 201):
        states = _frame(fakes, count, [[1000] * 4, [1000] * 4])
    assert physics.world.time_s == pytest.approx(0.5)
    for state in states:
        assert state["timestamp"] == pytest.approx(200 / 400)
        fx, fy, fz = state["imu"]["accel_body"]
        assert abs(fx) < 0.2 and abs(fy) < 0.2 and fz == pytest.approx(-9.81, abs=0.2)
        assert max(abs(w) for w in state["imu"]["gyro"]) < 0.01
        n, e, d = state["position"]
        assert abs(n) < 0.01 and abs(e) < 0.01 and -0.3 < d < 0.0
        assert max(abs(v) for v in state["velocity"]) < 0.05
        roll, pitch, yaw = state["attitude"]
        assert abs(roll) < 0.02 and abs(pitch) < 0.02
        assert yaw == pytest.approx(physics.world.heading_rad, abs=0.02)


def test_the_world_steps_only_when_every_firmware_has_sent_its_frame(bridge) -> None:
    """Lockstep: vehicle 1's frame waits, unanswered, however long vehicle 2's firmware
    takes; both are answered at the same timestamp once it comes. A frame sent again (its
    count unchanged) is answered again without a step."""
    physics, (one, two) = bridge
    one.send(servo(1, [1000] * 4))
    assert _wait_frames(physics, 0) and one.nothing_waiting()
    two.send(servo(1, [1000] * 4))
    first = [one.state(), two.state()]
    assert first[0]["timestamp"] == first[1]["timestamp"] == pytest.approx(1 / 400)
    one.send(servo(1, [1000] * 4))  # frame 1 again
    assert one.state()["timestamp"] == first[0]["timestamp"] and physics.frames == 1


def test_motor_1_is_the_front_right_one(bridge) -> None:
    """ArduCopter's quad-X order: servo 1 alone spun up lifts the front right corner, so the
    airframe pitches up and rolls left (FRD: pitch positive, roll negative)."""
    physics, fakes = bridge
    for count in range(1, 121):  # 0.3 s: tipping, before it turns over
        states = _frame(fakes, count, [[1700, 1000, 1000, 1000], [1000] * 4])
    roll, pitch, _ = states[0]["attitude"]
    assert pitch > 0.05 and roll < -0.05
    assert max(abs(a) for a in states[1]["attitude"][:2]) < 0.02  # vehicle 2 untouched


def test_a_malformed_or_lost_packet_changes_nothing(bridge) -> None:
    """Garbage is counted and answered by nothing; a frame lost on its way leaves the world
    where it is until the firmware sends one (the world never runs ahead of it)."""
    physics, (one, two) = bridge
    one.send(b"not a servo packet")
    two.send(struct.pack("<HHI", 1, 2, 3))
    assert _wait_dropped(physics, 2)
    assert one.nothing_waiting() and two.nothing_waiting() and physics.frames == 0
    states = _frame([one, two], 1, [[1000] * 4, [1000] * 4])
    assert states[0]["timestamp"] == pytest.approx(1 / 400)


def _wait_frames(physics: JsonPhysics, frames: int) -> bool:
    """The bridge has read what was sent and stepped ``frames`` times: it has read a
    packet when its sender is known."""
    return _until(lambda: physics.senders[0] is not None and physics.frames == frames)


def _wait_dropped(physics: JsonPhysics, count: int) -> bool:
    return _until(lambda: sum(physics.dropped.values()) >= count)


def _until(done) -> bool:
    event = threading.Event()
    for _ in range(int(WALL_S / 0.005)):
        if done():
            return True
        event.wait(0.005)
    return False
