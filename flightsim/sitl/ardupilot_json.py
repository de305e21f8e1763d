"""flightsim's world as the physics of real ArduCopter SITLs, over ArduPilot's JSON interface
(``arducopter --model JSON:127.0.0.1``; libraries/SITL/SIM_JSON.cpp, and
libraries/SITL/examples/JSON/readme.md in ArduPilot).

Instance N of the firmware sends its servo outputs, one binary packet a frame, to UDP
9002 + 10 N and waits for the vehicle's state back, one line of compact JSON, to the
packet's sender. Vehicle i of the world answers instance ``instance + i``: its motors 1-4
take servo outputs 1-4 (ArduCopter's quad-X order, the F450's too), the world's own
autopilot stays disarmed, and the state is the airframe's truth (the firmware adds its own
sensor noise): the time, the body rates and the specific force, position, velocity and
attitude, in the vehicle's local NED from its home (the firmware's ``--home``).

Lockstep: once every vehicle's firmware has sent its next frame, the firmware's clock moves
on by one frame (1 / frame_rate, ArduCopter's 1200 Hz: its gyro and main loop need more than
twice its 400 Hz loop), the world steps as far as that clock has reached (its own 200 Hz
steps, the motors each at its newest output), and every vehicle is answered at that clock,
in the world's newest state. A firmware that is slow holds the world, and the others, at
that frame. A frame sent again (the same frame_count, as ArduPilot re-sends after a
silence) is answered again without moving on. A packet that is no servo packet is counted
and said once, and changes nothing.
"""

from __future__ import annotations

import json
import selectors
import socket
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from flightsim.physics.airframe import AirframeState
from flightsim.world.world import World
from mav_common.errors import UserError

JSON_PORT = 9002  # instance N listens on JSON_PORT + 10 N
SERVO_16 = (18458, struct.Struct("<HHI16H"))  # magic, and the packet
SERVO_32 = (29569, struct.Struct("<HHI32H"))  # with SERVO_32_ENABLE
MOTORS = 4
PWM_MIN_US, PWM_RANGE_US = 1000, 1000  # MOT_PWM_MIN and its span to MOT_PWM_MAX
MAX_PACKET = 1024
WAIT_S = 0.5  # wall time between looks at whether to stop, while no frame comes


class ServoPacketError(ValueError):
    """Bytes that are no ArduPilot servo packet."""


@dataclass(frozen=True)
class ServoFrame:
    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]

    def motor_outputs(self) -> tuple[float, ...]:
        """Motors 1-4 as ESC commands, 0..1 from MOT_PWM_MIN to MOT_PWM_MAX; an output of 0
        (a channel not yet driven) is a motor stopped."""
        return tuple(
            min(1.0, max(0.0, (pwm - PWM_MIN_US) / PWM_RANGE_US)) for pwm in self.pwm_us[:MOTORS]
        )


def parse_servo(data: bytes) -> ServoFrame:
    """One servo packet of 16 or 32 channels; ServoPacketError saying why not."""
    if len(data) < 2:
        raise ServoPacketError(f"{len(data)} bytes, too short for a servo packet")
    (magic,) = struct.unpack_from("<H", data)
    for known, layout in (SERVO_16, SERVO_32):
        if magic == known:
            if len(data) != layout.size:
                raise ServoPacketError(
                    f"{len(data)} bytes with magic {magic}, which takes {layout.size}"
                )
            _, rate_hz, count, *pwm = layout.unpack(data)
            if rate_hz == 0:
                raise ServoPacketError("a frame rate of 0")
            return ServoFrame(rate_hz, count, tuple(pwm))
    raise ServoPacketError(f"magic {magic}, not {SERVO_16[0]} or {SERVO_32[0]}")


def state_line(time_s: float, state: AirframeState) -> bytes:
    """The JSON the firmware takes for one vehicle, on a line of its own."""
    fields = {
        "timestamp": round(time_s, 6),
        "imu": {
            "gyro": [round(v, 6) for v in state.rates_frd_rps],
            "accel_body": [round(v, 5) for v in state.specific_force_frd_mps2],
        },
        "position": [round(v, 4) for v in state.pos_ned_m],
        "attitude": [round(state.roll_rad, 6), round(state.pitch_rad, 6), round(state.yaw_rad, 6)],
        "velocity": [round(v, 4) for v in state.vel_ned_mps],
    }
    return ("\n" + json.dumps(fields, separators=(",", ":")) + "\n").encode()


class JsonPhysics:
    """Serves ``world``'s vehicles to the firmware instances from ``instance`` on;
    ``run()`` until ``stop()``. UserError if a port is taken."""

    def __init__(
        self, world: World, instance: int = 0, say: Callable[[str], None] = lambda line: None
    ) -> None:
        self.world = world
        self.say = say
        self.sockets: list[socket.socket] = []
        self.selector = selectors.DefaultSelector()
        for i in range(len(world.vehicles)):
            port = JSON_PORT + 10 * (instance + i)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind(("127.0.0.1", port))
            except OSError as exc:
                sock.close()
                self.close()
                raise UserError(f"cannot listen on UDP 127.0.0.1:{port} ({exc.strerror})") from None
            sock.setblocking(False)
            self.selector.register(sock, selectors.EVENT_READ, i)
            self.sockets.append(sock)
        count = len(self.sockets)
        self.senders: list[tuple[str, int] | None] = [None] * count
        self.pending: list[ServoFrame | None] = [None] * count  # each one's next frame
        self.last_count: list[int | None] = [None] * count  # the frame each was answered for
        self.frame_rate_hz: list[int | None] = [None] * count
        self.dropped: Counter[str] = Counter()
        self.frames = 0  # frames answered in lockstep
        self.time_s = 0.0  # the firmware's clock: a frame at a time
        self.stopping = False

    def stop(self) -> None:
        self.stopping = True

    def run(self, until: Callable[[], bool] = lambda: False) -> None:
        while not self.stopping and not until():
            for key, _ in self.selector.select(WAIT_S):
                self._receive(key.data)
            if all(frame is not None for frame in self.pending):
                self._step()

    def _receive(self, index: int) -> None:
        sock = self.sockets[index]
        while True:
            try:
                data, sender = sock.recvfrom(MAX_PACKET)
            except BlockingIOError:
                return
            try:
                frame = parse_servo(data)
            except ServoPacketError as exc:
                if not self.dropped:
                    self.say(f"vehicle {index + 1}: a packet dropped: {exc} (said once)")
                self.dropped[f"vehicle {index + 1}: not a servo packet"] += 1
                continue
            self.senders[index] = sender
            if self.frame_rate_hz[index] is None:
                self.say(
                    f"vehicle {index + 1}: ArduPilot at {sender[0]}:{sender[1]}, "
                    f"{frame.frame_rate_hz} frames a second"
                )
            self.frame_rate_hz[index] = frame.frame_rate_hz
            if frame.frame_count == self.last_count[index]:  # sent again: answered again
                self._answer(index)
            else:
                self.pending[index] = frame

    def _step(self) -> None:
        world = self.world
        for vehicle, frame in zip(world.vehicles, self.pending, strict=True):
            vehicle.airframe.drive_motors(frame.motor_outputs())
        self.time_s = (self.frames + 1) / min(frame.frame_rate_hz for frame in self.pending)
        while world.time_s + world.dt_s <= self.time_s + 1e-9:
            world.step()
        self.frames += 1
        for index, frame in enumerate(self.pending):
            self.last_count[index] = frame.frame_count
            self.pending[index] = None
            self._answer(index)

    def _answer(self, index: int) -> None:
        state = self.world.vehicles[index].airframe.state()
        try:
            self.sockets[index].sendto(state_line(self.time_s, state), self.senders[index])
        except OSError:
            self.dropped[f"vehicle {index + 1}: reply not sent"] += 1

    def close(self) -> None:
        self.selector.close()
        for sock in self.sockets:
            sock.close()
