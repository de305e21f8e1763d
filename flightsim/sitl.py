"""``flightsim sitl``: every simulated vehicle behind its own MAVLink endpoint, as ArduPilot SITL.

Vehicle i (from 0) has sysid i+1, serves MAVLink 2 on TCP 127.0.0.1:5760+10i to any number of
clients, and sends its telemetry to UDP 127.0.0.1:14550+10i as well. The world runs at real time
times ``speedup``; sockets are served while it waits for the wall clock.
"""

from __future__ import annotations

import selectors
import socket
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.clock import RealTime
from flightsim.contacts import Event
from flightsim.mavlink_vehicle import MavlinkVehicle
from flightsim.message_spec import message_of
from flightsim.world import World
from mav_common.errors import UserError
from mav_common.protocol import pack_frame
from mav_common.tlog import TlogWriter

TCP_BASE_PORT = 5760
UDP_BASE_PORT = 14550
PORT_STRIDE = 10
MAX_READ_BYTES = 512  # per read: small enough to keep a flood's parsing time in check
MAX_OUTBOX_BYTES = 256 * 1024  # frames queued for a client that does not read, at most
POLL_EVERY_S = 0.01  # simulated time between socket polls and stream checks
# Simulated time between socket polls while the world runs behind the wall clock: the
# streams' frames queue meanwhile (their contents and stamps are unchanged), so that a high
# speed-up is not spent on system calls.
BEHIND_IO_EVERY_S = 0.05
# Frames sent in one UDP datagram, at most: whole frames within an Ethernet MTU, as
# ArduPilot packs its UDP telemetry.
UDP_DATAGRAM_BYTES = 1400


@dataclass
class _Client:
    sock: socket.socket
    parser: mavlink.MAVLink = field(default_factory=lambda: _robust_parser())
    outbox: bytearray = field(default_factory=bytearray)  # whole frames not yet sent


def _robust_parser() -> mavlink.MAVLink:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


class Endpoint:
    """One vehicle's sockets: a TCP server with its clients, and a UDP sender."""

    def __init__(
        self,
        face: MavlinkVehicle,
        index: int,
        tlog: TlogWriter | None,
        selector: selectors.BaseSelector,
    ) -> None:
        self.face = face
        self.selector = selector
        self.tlog = tlog
        self.tcp_port = TCP_BASE_PORT + PORT_STRIDE * index
        self.udp_port = UDP_BASE_PORT + PORT_STRIDE * index
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.server.bind(("127.0.0.1", self.tcp_port))
        except OSError as exc:
            self.server.close()
            raise UserError(
                f"cannot listen on TCP 127.0.0.1:{self.tcp_port} ({exc.strerror}); "
                "is another SITL running?"
            ) from None
        self.server.listen(8)
        self.server.setblocking(False)
        selector.register(self.server, selectors.EVENT_READ, (self, None))
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.setblocking(False)
        self.clients: list[_Client] = []
        self._udp_frames: list[bytes] = []  # stream frames not yet sent to the UDP port
        self.errors: Counter[str] = Counter()

    def accept(self) -> None:
        try:
            sock, _ = self.server.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = _Client(sock)
        self.clients.append(client)
        self.selector.register(sock, selectors.EVENT_READ, (self, client))

    def read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(MAX_READ_BYTES)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self.drop(client)
            return
        for msg in client.parser.parse_buffer(data) or []:
            if self.tlog is not None and not isinstance(msg, mavlink.MAVLink_bad_data):
                self.tlog.write(msg.get_msgbuf())
            replies = self.face.handle(msg)
            self.send(replies, [client])

    def drop(self, client: _Client) -> None:
        self.selector.unregister(client.sock)
        client.sock.close()
        self.clients.remove(client)

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        frame = pack_frame(self.face.mav, msg)
        if self.tlog is not None:
            self.tlog.write(frame)
        return frame

    def _queue(self, frames: list[bytes], clients: list[_Client]) -> None:
        """Queue ``frames`` for each client. A client too slow to keep up loses whole frames,
        never parts of one, so its stream stays in sync."""
        for client in clients:
            outbox = client.outbox
            for frame in frames:
                if len(outbox) + len(frame) > MAX_OUTBOX_BYTES:
                    self.errors["client too slow: frame skipped"] += 1
                else:
                    outbox += frame

    def _flush_client(self, client: _Client) -> None:
        """Send what the client's socket takes of its outbox, in one call."""
        try:
            sent = client.sock.send(client.outbox)
        except BlockingIOError:
            return
        except OSError:
            self.drop(client)
            return
        del client.outbox[:sent]

    def send(self, messages: list[mavlink.MAVLink_message], clients: list[_Client]) -> None:
        """Replies, to the clients that asked, at once: after what is queued for them."""
        if not messages:
            return
        self._queue([self.pack(msg) for msg in messages], clients)
        for client in list(clients):
            if client in self.clients:
                self._flush_client(client)

    def broadcast(self, messages: list[mavlink.MAVLink_message]) -> None:
        """Streams, queued for every TCP client and the UDP ground-station port until
        ``flush()``."""
        if messages:
            frames = [self.pack(msg) for msg in messages]
            self._queue(frames, self.clients)
            self._udp_frames += frames

    def flush(self) -> None:
        """Send what is queued: each client's frames in one call, and the UDP frames in as few
        datagrams as UDP_DATAGRAM_BYTES allows, as ArduPilot packs its UDP telemetry."""
        for client in list(self.clients):
            if client.outbox:
                self._flush_client(client)
        datagram = bytearray()
        for frame in self._udp_frames:
            if datagram and len(datagram) + len(frame) > UDP_DATAGRAM_BYTES:
                self._send_udp(datagram)
                datagram = bytearray()
            datagram += frame
        if datagram:
            self._send_udp(datagram)
        self._udp_frames.clear()

    def _send_udp(self, datagram: bytearray) -> None:
        try:
            self.udp.sendto(datagram, ("127.0.0.1", self.udp_port))
        except OSError:
            self.errors["udp send failed"] += 1

    def close(self) -> None:
        for client in list(self.clients):
            self.drop(client)
        self.selector.unregister(self.server)
        self.server.close()
        self.udp.close()
        if self.tlog is not None:
            self.tlog.close()


class Sitl:
    """Runs ``world`` at ``speedup`` times real time and serves every vehicle's endpoint."""

    def __init__(
        self,
        world: World,
        speedup: float,
        tlog_dir: Path | None = None,
        on_event: Callable[[Event], None] = lambda event: None,
    ) -> None:
        self.world = world
        self.on_event = on_event
        self._epoch_us = int(time.time() * 1e6)
        self.clock = RealTime(speedup)
        self.endpoints: list[Endpoint] = []
        self.selector = selectors.DefaultSelector()
        try:
            for i in range(len(world.vehicles)):
                tlog = (
                    TlogWriter(tlog_dir / f"vehicle{i + 1}.tlog", self._tlog_clock)
                    if tlog_dir
                    else None
                )
                face = MavlinkVehicle(world, i, self._epoch_us)
                self.endpoints.append(Endpoint(face, i, tlog, self.selector))
        except BaseException:
            self.close()
            raise
        self.stopping = False

    def _serve(self, timeout_s: float) -> None:
        """Waiting at most ``timeout_s``, give every ready socket one turn: an accept, or one
        read of at most MAX_READ_BYTES. No client can take another's turn."""
        for key, _ in self.selector.select(max(timeout_s, 0.0)):
            ep, client = key.data
            if client is None:
                ep.accept()
            elif client in ep.clients:
                ep.read(client)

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
            for ep in self.endpoints:
                ep.broadcast([message_of(spec) for spec in ep.face.due(world.time_s)])
            polls_since_io += 1
            deadline = self.clock.wall_deadline(world.time_s)
            if polls_since_io < polls_per_io_behind and time.monotonic() >= deadline:
                continue  # behind the wall clock: catch up before the next system calls
            polls_since_io = 0
            for ep in self.endpoints:
                ep.flush()
            # One turn each even when running behind; more only while ahead of the clock. So a
            # flooding client costs the physics at most one short read per turn.
            self._serve(0.0)
            while not self.stopping and (wait := deadline - time.monotonic()) > 0:
                self._serve(wait)

    def stop(self) -> None:
        self.stopping = True

    def _tlog_clock(self) -> int:
        """Tlog stamps on the simulated clock, from the wall time at start, so that a log
        recorded at any speed-up replays at the vehicle's own pace."""
        return self._epoch_us + int(self.world.time_s * 1e6)

    def summary(self) -> list[str]:
        """One line per vehicle: what it dropped and what its autopilot refused."""

        def counts(counter: Counter[str]) -> str:
            total = sum(counter.values())
            detail = ", ".join(f"{k} {n}" for k, n in sorted(counter.items()))
            return f"{total}" + (f" ({detail})" if detail else "")

        return [
            f"vehicle {ep.face.sysid}: dropped {counts(ep.face.dropped)}; "
            f"refused {counts(ep.face.refused)}; send errors {counts(ep.errors)}"
            for ep in self.endpoints
        ]

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
        self.world.close()
