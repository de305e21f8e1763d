"""``flightsim sitl``: every simulated vehicle behind its own MAVLink endpoint, as ArduPilot SITL.

The world runs here at real time times ``speedup``, with each vehicle's MAVLink face
(mavlink/mavlink_vehicle.py); the sockets, sequence numbers and tlogs are the link process's
(link.py), which packs and sends what this process hands it. Vehicle i (from 0) of instance
N has sysid i+1 and serves TCP 127.0.0.1:5760+10(N+i), sending its streams to UDP
127.0.0.1:14550+10(N+i) too. The world waits for the clients that keep pace with it
(pacing.py), and does not catch up the time it waited.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.sim_params import fault_settings
from flightsim.mavlink.mavlink_vehicle import STREAM_CHECK_S, MavlinkVehicle
from flightsim.mavlink.message_spec import spec_of
from flightsim.physics.contacts import Event
from flightsim.sitl.link import robust_parser
from flightsim.sitl.link_process import LinkProcess
from flightsim.sitl.link_records import ALL_CLIENTS, Outgoing
from flightsim.sitl.pacing import Pacing
from flightsim.world.clock import RealTime
from flightsim.world.world import World
from mav_common.cli import FaultSpec
from mav_common.errors import UserError
from mav_common.firmware import DEFAULT_FIRMWARE, Firmware

POLL_EVERY_S = STREAM_CHECK_S  # simulated time between stream checks and turns for the clients
# Simulated time between hand-overs to the link while the world runs behind the wall clock:
# the streams' messages wait meanwhile (their contents and stamps are unchanged), so that a
# high speed-up is not spent on system calls.
BEHIND_IO_EVERY_S = 0.05
# Simulated time the world catches up at most when it has fallen behind the wall clock (a
# busy machine): beyond, the time is slipped, as ArduPilot SITL's, not run through in a burst
# that its companions could not follow.
CATCH_UP_S = 0.5
HOLD_POLL_S = 0.002  # wall time between looks at the clients while waiting for one
WAIT_FOR_CLIENTS_S = 600.0  # wall time ``wait`` gives every vehicle to get a client


class Sitl:
    """Runs ``world`` at ``speedup`` times real time and serves every vehicle through the
    link process on the ports of ``instance``; UserError if that cannot start (a port in use).
    With ``pace``, the world waits for the clients that keep pace with it. Each of ``faults``
    is made at its simulated time, by the SIM_ parameters that make it (config/sim_params.py);
    ``firmware`` is the ArduCopter release the autopilots answer as."""

    def __init__(
        self,
        world: World,
        speedup: float,
        tlog_dir: Path | None = None,
        on_event: Callable[[Event], None] = lambda event: None,
        instance: int = 0,
        pace: bool = True,
        report: Callable[[str], None] = lambda line: None,
        faults: list[FaultSpec] | None = None,
        firmware: Firmware = DEFAULT_FIRMWARE,
    ) -> None:
        self.world = world
        self._faults = sorted(faults or [], key=lambda f: f.at_s)  # not made yet
        self.faults_made: list[str] = []
        self.on_event = on_event
        self.report = report
        self.speedup = speedup
        epoch_us = int(time.time() * 1e6)
        self.faces = [
            MavlinkVehicle(world, i, epoch_us, firmware) for i in range(len(world.vehicles))
        ]
        self._decoders = [robust_parser() for _ in self.faces]  # a client's frames, whole
        self._outgoing: list[Outgoing] = []  # made, not yet handed to the link
        self.link_errors: list[Counter[str]] | None = None  # the link's, once it has stopped
        self.pacing = Pacing() if pace else None
        self.clients: list[set[int]] = [set() for _ in self.faces]  # each vehicle's TCP clients
        try:
            self.link = LinkProcess(len(self.faces), tlog_dir, epoch_us, instance)
        except BaseException:
            world.close()
            raise
        # From here: the world's time 0 is now, with its links ready.
        self.clock = RealTime(speedup)
        self.stopping = False

    def _hand_over(self) -> None:
        if self._outgoing:
            self.link.send(self._outgoing)
            self._outgoing = []

    def _serve(self, timeout_s: float) -> None:
        """Waiting at most ``timeout_s``, act on what one client sent, and hand over the
        replies at once (after the streams made before them)."""
        record = self.link.receive(max(timeout_s, 0.0))
        if record is None:
            return
        vehicle, client_id = record[1], record[2]
        if record[0] == "joined":
            self.clients[vehicle].add(client_id)
            return
        if record[0] == "gone":
            self.clients[vehicle].discard(client_id)
            if self.pacing is not None:
                self.pacing.gone((vehicle, client_id))
            return
        face, decoder, now = self.faces[vehicle], self._decoders[vehicle], self.world.time_s
        for data, reason in record[3]:
            if reason is None:
                messages = decoder.parse_buffer(data) or []
            else:
                messages = [mavlink.MAVLink_bad_data(data, reason)]
            for msg in messages:
                if self.pacing is not None and msg.get_type() == "TIMESYNC" and msg.tc1 != 0:
                    if self.pacing.answered((vehicle, client_id), msg.ts1, time.monotonic()):
                        self.report(
                            f"vehicle {face.sysid}: client {client_id} answers TIMESYNC: "
                            "the world keeps pace with it"
                        )
                    continue
                for reply in face.handle(msg):
                    self._outgoing.append((now, vehicle, client_id, *spec_of(reply)))
        self._hand_over()

    def _keep_pace(self) -> None:
        """Wait while a client that keeps pace is more than pacing.LAG_S behind the world;
        the wall time waited is slipped, not caught up afterwards."""
        pacing, now, wall = self.pacing, self.world.time_s, time.monotonic()
        ts1_ns = pacing.request(now, wall)
        if ts1_ns is not None:
            for i, face in enumerate(self.faces):
                request = face.mav.timesync_encode(0, ts1_ns)
                self._outgoing.append((now, i, ALL_CLIENTS, *spec_of(request)))
        for vehicle, client_id in pacing.stalled(wall):
            self.report(
                f"vehicle {vehicle + 1}: client {client_id} stopped answering TIMESYNC: "
                f"no longer waited for (at t = {now:.3f} s)"
            )
        if pacing.waiting_for(now, wall) is None:
            return
        self._hand_over()
        while not self.stopping and pacing.waiting_for(now, time.monotonic()) is not None:
            self._serve(HOLD_POLL_S)
        pacing.held_wall_s += time.monotonic() - wall
        self.clock.slip(now)

    def wait_for_clients(self) -> None:
        """Hold the world at its start until every vehicle has a TCP client, as ArduPilot
        SITL waits on SERIAL0, so that a flight's simulated time does not depend on how long
        its companions take to start; UserError after WAIT_FOR_CLIENTS_S."""
        give_up_s = time.monotonic() + WAIT_FOR_CLIENTS_S
        while not self.stopping and not all(self.clients):
            if time.monotonic() > give_up_s:
                waiting = [f.sysid for f, c in zip(self.faces, self.clients, strict=True) if not c]
                raise UserError(
                    f"no client connected to vehicle {', '.join(map(str, waiting))} within "
                    f"{WAIT_FOR_CLIENTS_S:g} s of wall time (--wait)"
                )
            self._serve(0.05)
        self.clock = RealTime(self.speedup)  # time 0 is now

    def run(self, until_s: float | None = None) -> None:
        """Fly until ``until_s`` (simulated) or until ``stop()``."""
        world = self.world
        steps_per_poll = max(1, round(POLL_EVERY_S / world.dt_s))
        polls_per_io_behind = max(1, round(BEHIND_IO_EVERY_S / POLL_EVERY_S))
        polls_since_io = 0
        reported = len(world.events)
        while not self.stopping and (until_s is None or world.time_s < until_s):
            if self.pacing is not None:
                self._keep_pace()
            for _ in range(steps_per_poll):
                world.step()
            while self._faults and world.time_s >= self._faults[0].at_s:
                self._make(self._faults.pop(0))
            for event in world.events[reported:]:
                self.on_event(event)
            reported = len(world.events)
            now = world.time_s
            for i, face in enumerate(self.faces):
                self._outgoing += [(now, i, ALL_CLIENTS, *spec) for spec in face.due(now)]
            polls_since_io += 1
            deadline = self.clock.wall_deadline(now)
            if time.monotonic() >= deadline:  # behind the wall clock
                self.clock.slip(now, CATCH_UP_S)
                if polls_since_io < polls_per_io_behind:
                    continue  # catch up before the next system calls
            polls_since_io = 0
            self._hand_over()
            # One client's turn even when running behind; more only while ahead of the
            # clock. So a flooding client costs the physics at most one short read per turn.
            self._serve(0.0)
            while not self.stopping and (wait := deadline - time.monotonic()) > 0:
                self._serve(wait)

    def _make(self, fault: FaultSpec) -> None:
        settings = fault_settings(fault.kind, fault.value)
        for name, value in settings.items():
            self.world.set_param(fault.drone - 1, name, value)
        said = ", ".join(f"{name} = {value:g}" for name, value in settings.items())
        line = f"t = {self.world.time_s:.1f} s: {fault.kind} on vehicle {fault.drone} ({said})"
        self.faults_made.append(line)
        self.report(f"fault: {line}")

    def stop(self) -> None:
        self.stopping = True

    def summary(self) -> list[str]:
        """One line per vehicle: what it dropped, what its autopilot refused, and the
        telemetry it could not send as it was (a non-finite or out-of-range field); then the
        pace the world kept."""

        def counts(counter: Counter[str]) -> str:
            total = sum(counter.values())
            detail = ", ".join(f"{k} {n}" for k, n in sorted(counter.items()))
            return f"{total}" + (f" ({detail})" if detail else "")

        sent = [counts(c) for c in self.link_errors] if self.link_errors else None
        lines = [
            f"vehicle {face.sysid}: dropped {counts(face.dropped)}; "
            f"refused {counts(face.refused)}; "
            f"send errors {sent[i] if sent else 'unknown (the link process had ended)'}; "
            f"telemetry not sent {counts(face.telemetry.refused)}, "
            f"clamped {counts(face.telemetry.clamped)}"
            for i, face in enumerate(self.faces)
        ]
        wall_s = self.clock.elapsed_s()
        pace = f"{self.world.time_s / wall_s:.1f}x" if wall_s > 0 else "unknown"
        held = "" if self.pacing is None else f", {self.pacing.held_wall_s:.1f} s of it waiting "
        held += "for its clients" if held else ""
        lines += [f"fault made: {line}" for line in self.faults_made]
        lines.append(
            f"pace: {self.world.time_s:.1f} s simulated in {wall_s:.1f} s of wall time{held}: "
            f"{pace} (asked {self.speedup:g}x)"
        )
        return lines

    def close(self) -> None:
        """Stop the link (its tlogs flushed) and close the world."""
        errors = self.link.stop()
        if errors is not None:
            self.link_errors = [Counter(e) for e in errors]
        self.world.close()
