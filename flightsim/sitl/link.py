"""The SITL's link process: every vehicle's sockets, sequence numbers and tlogs.

``flightsim sitl`` runs the world in one process and its MAVLink links in this one beside
it, so that building, packing and sending the frames (pymavlink's work, about 4 µs a
message) runs on another core instead of in the physics' way.

Vehicle i (from 0) of instance N has sysid i+1, serves MAVLink 2 on TCP 127.0.0.1:5760+10(N+i)
to any number of clients, and sends its streams to UDP 127.0.0.1:14550+10(N+i) as well, as
ArduPilot SITL's instances (``-I N``) do.

The physics process (sitl.py, through link_process.py's ``LinkProcess``) hands over messages
as specs (mavlink/message_spec.py), in the order it made them, each with the simulated time it was
made at and whom it is for: every TCP client and the UDP port (a stream), or one client (a
reply). As ArduPilot numbers each channel's frames apart, every TCP client and the UDP port
has its own sequence numbers: the link packs a message once for each channel it goes to,
writes the tlog (a stream as the UDP port gets it, a reply as its client does) and sends
it. What a client sends, it hands back frame by frame, and it says when a client joins or
goes. The two speak in link_records.py's records over a Unix socket pair.

The link never blocks on the physics process. While idle it looks at the socket pair every
IDLE_POLL_S of wall time rather than waiting on it, so that the physics process's sends
never have to wake it: a wakeup for each send costs the physics process more than packing
does. It stops when asked, or when the physics process's end of the pair closes.
"""

from __future__ import annotations

import argparse
import selectors
import signal
import socket
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from select import select

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.mavlink.message_spec import message_of
from flightsim.sitl.link_records import ALL_CLIENTS, Heard, Outgoing, Records, record
from mav_common.errors import UserError
from mav_common.protocol import AUTOPILOT_COMPID, pack_frame
from mav_common.tlog import TlogWriter

TCP_BASE_PORT = 5760
UDP_BASE_PORT = 14550
PORT_STRIDE = 10
MAX_READ_BYTES = 512  # per read: small enough to keep a flood's parsing time in check
MAX_OUTBOX_BYTES = 256 * 1024  # frames queued for a client that does not read, at most
# Frames sent in one UDP datagram, at most: whole frames within an Ethernet MTU, as
# ArduPilot packs its UDP telemetry.
UDP_DATAGRAM_BYTES = 1400
# Wall time between looks at the socket pair while there is nothing to do: what the world
# hands over then waits at most this long (20 ms of simulated time at 20x). A millisecond is
# epoll's resolution; finer polling costs an idle SITL a seventh of a core.
IDLE_POLL_S = 0.001
# Clients' frames the physics process has not taken yet, at most: beyond, the link stops
# reading its clients until it does, so a flood backs up into the flooding client's socket.
MAX_UNTAKEN_BYTES = 256 * 1024


def tcp_port(index: int, instance: int = 0) -> int:
    """Vehicle ``index``'s TCP port in SITL instance ``instance``."""
    return TCP_BASE_PORT + PORT_STRIDE * (instance + index)


def udp_port(index: int, instance: int = 0) -> int:
    return UDP_BASE_PORT + PORT_STRIDE * (instance + index)


# --- the link process ---------------------------------------------------------------------


def channel_packer(sysid: int) -> mavlink.MAVLink:
    """One channel's packer: the vehicle's ids, and that channel's own sequence numbers."""
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)


@dataclass
class _Client:
    sock: socket.socket
    packer: mavlink.MAVLink
    parser: mavlink.MAVLink = field(default_factory=lambda: robust_parser())
    outbox: bytearray = field(default_factory=bytearray)  # whole frames not yet sent


def robust_parser() -> mavlink.MAVLink:
    """A parser that reports what is no frame as MAVLink_bad_data instead of raising."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


class Endpoint:
    """One vehicle's sockets (a TCP server with its clients, and a UDP sender), each with its
    own sequence numbers, and its tlog."""

    def __init__(
        self,
        index: int,
        instance: int,
        tlog: TlogWriter | None,
        selector: selectors.BaseSelector,
        on_client: Callable[[str, int, int], None],
    ) -> None:
        self.index = index
        self.udp_packer = channel_packer(index + 1)
        self.selector = selector
        self.tlog = tlog
        # ("joined" or "gone", vehicle index, client id) as a client comes and goes
        self.on_client = on_client
        self.udp_address = ("127.0.0.1", udp_port(index, instance))
        port = tcp_port(index, instance)
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.server.bind(("127.0.0.1", port))
        except OSError as exc:
            self.server.close()
            raise UserError(
                f"cannot listen on TCP 127.0.0.1:{port} ({exc.strerror}); "
                "is another SITL running? (--instance N moves every port by 10 N)"
            ) from None
        self.server.listen(8)
        self.server.setblocking(False)
        selector.register(self.server, selectors.EVENT_READ, (self, None))
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.setblocking(False)
        self.clients: dict[int, _Client] = {}
        self._udp_frames: list[bytes] = []  # stream frames not yet sent to the UDP port
        self.errors: Counter[str] = Counter()

    def accept(self, client_id: int) -> None:
        try:
            sock, _ = self.server.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.clients[client_id] = _Client(sock, channel_packer(self.index + 1))
        self.selector.register(sock, selectors.EVENT_READ, (self, client_id))
        self.on_client("joined", self.index, client_id)

    def read(self, client_id: int) -> list[Heard]:
        """One read of the client's socket, as frames (tlogged) and data that is none."""
        client = self.clients[client_id]
        try:
            data = client.sock.recv(MAX_READ_BYTES)
        except BlockingIOError:
            return []
        except OSError:
            data = b""
        if not data:
            self.drop(client_id)
            return []
        heard: list[Heard] = []
        for msg in client.parser.parse_buffer(data) or []:
            if isinstance(msg, mavlink.MAVLink_bad_data):
                heard.append((bytes(msg.data), msg.reason))
            else:
                frame = bytes(msg.get_msgbuf())
                self._log(frame)
                heard.append((frame, None))
        return heard

    def drop(self, client_id: int) -> None:
        client = self.clients.pop(client_id)
        self.selector.unregister(client.sock)
        client.sock.close()
        self.on_client("gone", self.index, client_id)

    def send(self, msg_id: int, args: tuple, client_id: int) -> None:
        """Pack one message for ``client_id``, or as a stream for every channel, and queue it."""
        msg = message_of((msg_id, args))
        if client_id == ALL_CLIENTS:
            frame = pack_frame(self.udp_packer, msg)
            self._udp_frames.append(frame)
            self._log(frame)
            for client in self.clients.values():
                self._queue(client, pack_frame(client.packer, msg))
            return
        client = self.clients.get(client_id)
        if client is not None:  # a client gone: its reply with it
            frame = pack_frame(client.packer, msg)
            self._log(frame)
            self._queue(client, frame)

    def _log(self, frame: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(frame)

    def _queue(self, client: _Client, frame: bytes) -> None:
        """A client too slow to keep up loses whole frames, never parts of one, so its stream
        stays in sync (and its sequence numbers show the loss)."""
        if len(client.outbox) + len(frame) > MAX_OUTBOX_BYTES:
            self.errors["client too slow: frame skipped"] += 1
        else:
            client.outbox += frame

    def flush(self) -> None:
        """Send what is queued: each client's frames in one call, and the UDP frames in as few
        datagrams as UDP_DATAGRAM_BYTES allows, as ArduPilot packs its UDP telemetry."""
        for client_id, client in list(self.clients.items()):
            if client.outbox:
                try:
                    sent = client.sock.send(client.outbox)
                except BlockingIOError:
                    continue
                except OSError:
                    self.drop(client_id)
                    continue
                del client.outbox[:sent]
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
            self.udp.sendto(datagram, self.udp_address)
        except OSError:
            self.errors["udp send failed"] += 1

    def close(self) -> None:
        for client_id in list(self.clients):
            self.drop(client_id)
        self.selector.unregister(self.server)
        self.server.close()
        self.udp.close()
        if self.tlog is not None:
            self.tlog.close()


class Link:
    """The link process's work, on its end of the socket pair (``channel``)."""

    def __init__(
        self,
        channel: socket.socket,
        vehicles: int,
        instance: int,
        tlog_dir: Path | None,
        epoch_us: int,
    ) -> None:
        self.channel = channel
        self.epoch_us = epoch_us
        self.time_s = 0.0  # the simulated time of the newest message handed over
        self.selector = selectors.DefaultSelector()
        self.endpoints: list[Endpoint] = []
        self._records = Records()
        self._untaken = bytearray()  # records for the physics process, not yet sent
        self._next_client_id = 0
        try:
            for i in range(vehicles):
                tlog = (
                    TlogWriter(tlog_dir / f"vehicle{i + 1}.tlog", self._tlog_clock)
                    if tlog_dir
                    else None
                )
                self.endpoints.append(Endpoint(i, instance, tlog, self.selector, self._client))
        except BaseException:
            self.close()
            raise

    def _client(self, kind: str, vehicle: int, client_id: int) -> None:
        self._untaken += record((kind, vehicle, client_id))

    def _tlog_clock(self) -> int:
        """Tlog stamps on the simulated clock, from the wall time at start, so that a log
        recorded at any speed-up replays at the vehicle's own pace."""
        return self.epoch_us + int(self.time_s * 1e6)

    def run(self) -> bool:
        """Serve until the physics process asks to stop (True) or is gone (False)."""
        idle = False
        while True:
            if len(self._untaken) < MAX_UNTAKEN_BYTES:
                self._serve_clients(IDLE_POLL_S if idle else 0.0)
            elif idle:
                select([], [], [], IDLE_POLL_S)
            records = self._receive()
            if records is None:
                return False
            for rec in records:
                if rec[0] == "stop":
                    self._flush()
                    return True
                self._send(rec[1])
            if records:
                self._flush()
            if self._untaken and not self._hand_back():
                return False
            idle = not records

    def _serve_clients(self, timeout_s: float) -> None:
        """Every ready socket gets one turn: an accept, or one read of MAX_READ_BYTES."""
        for key, _ in self.selector.select(timeout_s):
            ep, client_id = key.data
            if client_id is None:
                ep.accept(self._next_client_id)
                self._next_client_id += 1
            elif client_id in ep.clients:
                heard = ep.read(client_id)
                if heard:
                    self._untaken += record(("heard", ep.index, client_id, heard))

    def _receive(self) -> list | None:
        """The physics process's records that have arrived; None once it is gone."""
        records = []
        while True:
            try:
                data = self.channel.recv(65536)
            except BlockingIOError:
                return records
            except OSError:
                return None
            if not data:
                return None
            records += self._records.feed(data)

    def _send(self, outgoing: list[Outgoing]) -> None:
        endpoints = self.endpoints
        for time_s, vehicle, client_id, msg_id, args in outgoing:
            self.time_s = time_s
            endpoints[vehicle].send(msg_id, args, client_id)

    def _flush(self) -> None:
        for ep in self.endpoints:
            ep.flush()

    def _hand_back(self) -> bool:
        """Send the physics process what it can take of the clients' frames; False once it
        is gone."""
        try:
            sent = self.channel.send(self._untaken)
        except BlockingIOError:
            return True
        except OSError:
            return False
        del self._untaken[:sent]
        return True

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
        self.selector.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="The link process of flightsim sitl, which starts it: not for use by hand."
    )
    parser.add_argument("--channel-fd", type=int, required=True, help="its socket-pair end")
    parser.add_argument("--vehicles", type=int, required=True)
    parser.add_argument("--instance", type=int, required=True, help="ports moved by 10 N")
    parser.add_argument("--epoch-us", type=int, required=True, help="Unix time at sim time 0")
    parser.add_argument("--tlog", type=Path, default=None, metavar="DIR")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the physics process decides when to stop
    channel = socket.socket(fileno=args.channel_fd)
    try:
        link = Link(channel, args.vehicles, args.instance, args.tlog, args.epoch_us)
    except UserError as exc:
        channel.sendall(record(("error", str(exc))))
        return 1
    channel.sendall(record(("ready",)))
    channel.setblocking(False)
    try:
        stopped = link.run()
    finally:
        link.close()
    if stopped:
        channel.setblocking(True)
        channel.sendall(record(("stopped", [dict(ep.errors) for ep in link.endpoints])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
