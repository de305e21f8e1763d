"""The in-process transport: the flightsim world's vehicles, spoken to through MAVLink frames.

Training and the estimator tests run the same world, autopilots and sensors as a live flight;
only the transport differs. Every message still goes through pymavlink's encode and decode,
in both directions, so that what the master sees and sends is exactly what it would on a link.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.mavlink_vehicle import MavlinkVehicle, pack_frame
from flightsim.world import World


class SimBus:
    def __init__(self, world: World, stream_intervals_s: dict[int, float] | None = None) -> None:
        self.world = world
        self.faces = [MavlinkVehicle(world, i) for i in range(len(world.vehicles))]
        for face in self.faces:
            face.intervals_s.update(stream_intervals_s or {})
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self._encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)

    def _roundtrip(self, frame: bytes) -> list[mavlink.MAVLink_message]:
        return self._decoder.parse_buffer(frame) or []

    def run(self, seconds: float, poll_s: float = 0.01) -> list[mavlink.MAVLink_message]:
        """Advance the world; return every telemetry message the vehicles sent, decoded."""
        out: list[mavlink.MAVLink_message] = []
        end = self.world.time_s + seconds - 1e-9
        while self.world.time_s < end:
            self.world.run(poll_s)
            for face in self.faces:
                for msg in face.due(self.world.time_s):
                    out += self._roundtrip(pack_frame(face.mav, msg))
        return out

    def send(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """Deliver a command to the vehicle it targets; return its replies, decoded."""
        replies: list[mavlink.MAVLink_message] = []
        for decoded in self._roundtrip(pack_frame(self._encoder, msg)):
            face = self.faces[decoded.target_system - 1]
            for reply in face.handle(decoded):
                replies += self._roundtrip(pack_frame(face.mav, reply))
        return replies
