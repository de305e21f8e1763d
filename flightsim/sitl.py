"""``flightsim sitl``: every simulated vehicle behind its own MAVLink endpoint, as ArduPilot SITL.

The world runs here at real time times ``speedup``, with each vehicle's MAVLink face
(mavlink_vehicle.py); the sockets, sequence numbers and tlogs are the link process's
(link.py), which packs and sends what this process hands it. Vehicle i (from 0) has sysid
i+1 and serves TCP 127.0.0.1:5760+10i, sending its streams to UDP 127.0.0.1:14550+10i too.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.clock import RealTime
from flightsim.contacts import Event
from flightsim.link import ALL_CLIENTS, LinkProcess, Outgoing, robust_parser
from flightsim.mavlink_vehicle import MavlinkVehicle
from flightsim.message_spec import spec_of
from flightsim.world import World

POLL_EVERY_S = 0.01  # simulated time between stream checks and turns for the clients
# Simulated time between hand-overs to the link while the world runs behind the wall clock:
# the streams' messages wait meanwhile (their contents and stamps are unchanged), so that a
# high speed-up is not spent on system calls.
BEHIND_IO_EVERY_S = 0.05


class Sitl:
    """Runs ``world`` at ``speedup`` times real time and serves every vehicle through the
    link process; UserError if that cannot start (a port in use)."""

    def __init__(
        self,
        world: World,
        speedup: float,
        tlog_dir: Path | None = None,
        on_event: Callable[[Event], None] = lambda event: None,
    ) -> None:
        self.world = world
        self.on_event = on_event
        epoch_us = int(time.time() * 1e6)
        self.clock = RealTime(speedup)
        self.faces = [MavlinkVehicle(world, i, epoch_us) for i in range(len(world.vehicles))]
        self._decoders = [robust_parser() for _ in self.faces]  # a client's frames, whole
        self._outgoing: list[Outgoing] = []  # made, not yet handed to the link
        self.link_errors: list[Counter[str]] | None = None  # the link's, once it has stopped
        try:
            self.link = LinkProcess(len(self.faces), tlog_dir, epoch_us)
        except BaseException:
            world.close()
            raise
        self.stopping = False

    def _hand_over(self) -> None:
        if self._outgoing:
            self.link.send(self._outgoing)
            self._outgoing = []

    def _serve(self, timeout_s: float) -> None:
        """Waiting at most ``timeout_s``, act on what one client sent, and hand over the
        replies at once (after the streams made before them)."""
        heard = self.link.receive(max(timeout_s, 0.0))
        if heard is None:
            return
        vehicle, client_id, frames = heard
        face, decoder, now = self.faces[vehicle], self._decoders[vehicle], self.world.time_s
        for data, reason in frames:
            if reason is None:
                messages = decoder.parse_buffer(data) or []
            else:
                messages = [mavlink.MAVLink_bad_data(data, reason)]
            for msg in messages:
                for reply in face.handle(msg):
                    self._outgoing.append((now, vehicle, client_id, *spec_of(reply)))
        self._hand_over()

    def run(self, until_s: float | None = None) -> None:
        """Fly until ``until_s`` (simulated) or until ``stop()``."""
        world = self.world
        steps_per_poll = max(1, round(POLL_EVERY_S / world.dt_s))
        polls_per_io_behind = max(1, round(BEHIND_IO_EVERY_S / POLL_EVERY_S))
        polls_since_io = 0
        reported = len(world.events)
        while not self.stopping and (until_s is None or world.time_s < until_s):
            for _ in range(steps_per_poll):
                world.step()
            for event in world.events[reported:]:
                self.on_event(event)
            reported = len(world.events)
            now = world.time_s
            for i, face in enumerate(self.faces):
                self._outgoing += [(now, i, ALL_CLIENTS, *spec) for spec in face.due(now)]
            polls_since_io += 1
            deadline = self.clock.wall_deadline(now)
            if polls_since_io < polls_per_io_behind and time.monotonic() >= deadline:
                continue  # behind the wall clock: catch up before the next system calls
            polls_since_io = 0
            self._hand_over()
            # One client's turn even when running behind; more only while ahead of the
            # clock. So a flooding client costs the physics at most one short read per turn.
            self._serve(0.0)
            while not self.stopping and (wait := deadline - time.monotonic()) > 0:
                self._serve(wait)

    def stop(self) -> None:
        self.stopping = True

    def summary(self) -> list[str]:
        """One line per vehicle: what it dropped and what its autopilot refused."""

        def counts(counter: Counter[str]) -> str:
            total = sum(counter.values())
            detail = ", ".join(f"{k} {n}" for k, n in sorted(counter.items()))
            return f"{total}" + (f" ({detail})" if detail else "")

        sent = [counts(c) for c in self.link_errors] if self.link_errors else None
        return [
            f"vehicle {face.sysid}: dropped {counts(face.dropped)}; "
            f"refused {counts(face.refused)}; "
            f"send errors {sent[i] if sent else 'unknown (the link process had ended)'}"
            for i, face in enumerate(self.faces)
        ]

    def close(self) -> None:
        """Stop the link (its tlogs flushed) and close the world."""
        errors = self.link.stop()
        if errors is not None:
            self.link_errors = [Counter(e) for e in errors]
        self.world.close()
