"""The in-process transport: the flightsim world's vehicles, spoken to through MAVLink frames.

Training and the estimator tests run the same world, autopilots, sensors *and mission* as a
live flight; only the transport differs. Every message still goes through pymavlink's encode
and decode, in both directions, so that what the master sees and sends is exactly what it
would on a link. Time is the world's: receiving advances it in lockstep.
"""

from __future__ import annotations

import math
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.mavlink.mavlink_vehicle import STREAM_CHECK_S, MavlinkVehicle
from flightsim.mavlink.message_spec import message_of
from flightsim.world.world import World
from mav_common.protocol import pack_frame


class SimBus:
    """A ``Transport`` (see link/pair_link.py) to every vehicle of ``world``; vehicle i is
    sysid i+1."""

    def __init__(
        self,
        world: World,
        source: tuple[int, int],
        stream_intervals_s: dict[int, float] | None = None,
    ) -> None:
        self.world = world
        self.faces = [MavlinkVehicle(world, i) for i in range(len(world.vehicles))]
        for face in self.faces:
            face.streams.intervals_s.update(stream_intervals_s or {})
        self._decoder = mavlink.MAVLink(None)
        self._encoder = mavlink.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
        self._replies: list[tuple[int, mavlink.MAVLink_message]] = []
        self.dropped: Counter[str] = Counter()  # no radio in-process: nothing to refuse

    def _roundtrip(self, frame: bytes) -> list[mavlink.MAVLink_message]:
        """The message a receiver decodes from one whole frame: the frame is known to start
        and end where the buffer does, so it is decoded without a stream parser's search."""
        return [self._decoder.decode(bytearray(frame))]

    def receive(self, wait_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        """The replies to what was sent, then ``wait_s`` of simulated time of telemetry, each
        message with the sysid of the vehicle that sent it. The world stops at every look
        at the streams that the SITL would make with one due (each STREAM_CHECK_S), so that
        every stream comes at its own rate, however long the wait."""
        out, self._replies = self._replies, []
        world = self.world
        end_s = world.time_s + wait_s
        while True:
            soonest_s = min(face.next_due_s for face in self.faces)
            checks = max(1, math.ceil((soonest_s - world.time_s) / STREAM_CHECK_S - 1e-6))
            world.run(min(end_s, world.time_s + checks * STREAM_CHECK_S) - world.time_s)
            for face in self.faces:
                for spec in face.due(world.time_s):
                    frame = pack_frame(face.mav, message_of(spec))
                    out += [(face.sysid, m) for m in self._roundtrip(frame)]
            if world.time_s >= end_s - 1e-9:
                return out

    def send(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        """Deliver a message to vehicle ``sysid``; its replies come with the next receive."""
        face = self.faces[sysid - 1]
        for decoded in self._roundtrip(pack_frame(self._encoder, msg)):
            for reply in face.handle(decoded):
                self._replies += [(sysid, m) for m in self._roundtrip(pack_frame(face.mav, reply))]
