"""``flightsim radio``: the radio channel between the companions, with seeded faults.

A UDP relay placed between the master (which sends to ``--listen``) and the slave (at
``--to``). Every datagram, in both directions, is lost with probability ``loss``, delayed by
``latency_ms`` ± ``jitter_ms`` (uniform), and lost whole during each outage. Like a radio
link, it keeps each direction in order: jitter delays a frame, it never overtakes the one
before (MAVLink 2 signing refuses a frame older than the last one heard, as a replay).
Latency and outages are simulated time, as the rest of the world, which the relay reads from
the drones' own telemetry as it passes (the newest ``time_boot_ms``, every few milliseconds
of it): a frame is released once that clock has moved on by its delay, so a SITL slower
than its speed-up (a busy machine) delays it as long in simulated time. Until the clock is
first read, frames pass undelayed. The frames are carried as bytes: the relay never decodes
what it forwards, so signatures pass through untouched.

With a ``baud`` it is a SiK telemetry radio pair: each companion's UART takes a frame in at
``baud`` (ten bits a byte), and the two radios share one half-duplex air link at
``air_kbps``, each frame with its packet's overhead (AIR_OVERHEAD_BYTES). A frame waits its
turn on the air behind every frame before it, either way; a frame that finds its radio's
buffer (SIK_BUFFER_BYTES) full is lost, and counted as over the bandwidth. Time on the wire
and on the air is simulated time, as the latency is.
"""

from __future__ import annotations

import heapq
import random
import selectors
import socket
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAX_DATAGRAM = 65535
RELEASE_POLL_S = 0.001  # wall time between looks at the queue while frames wait in it
# A SiK radio (the 3DR/HolyBro telemetry radio's firmware): its default AIR_SPEED, and what
# it adds to each packet on air (preamble, sync word, header, length and CRC).
SIK_AIR_KBPS = 64.0
AIR_OVERHEAD_BYTES = 13
SIK_BUFFER_BYTES = 2048  # a radio's serial buffer: what waits beyond it is lost
UART_BITS_PER_BYTE = 10  # 8N1: a start and a stop bit


@dataclass(frozen=True)
class Outage:
    start_s: float
    duration_s: float

    def covers(self, sim_s: float) -> bool:
        return self.start_s <= sim_s < self.start_s + self.duration_s


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    outages: tuple[Outage, ...] = ()
    baud: int = 0  # each companion's UART to its radio; 0: no bandwidth limit
    air_kbps: float = SIK_AIR_KBPS

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise ValueError("the loss is a probability below 1")
        if self.latency_ms < 0.0 or not 0.0 <= self.jitter_ms <= self.latency_ms:
            raise ValueError("the latency is not negative, and the jitter at most the latency")
        if self.baud < 0 or self.air_kbps <= 0.0:
            raise ValueError("the baud rate is not negative, and the air rate is positive")


class SikLink:
    """When each frame is through a SiK radio pair at ``baud`` and ``air_kbps``: its UART,
    then its turn on the shared air; None for a frame its radio's buffer has no room for."""

    def __init__(self, baud: int, air_kbps: float) -> None:
        self.uart_s_per_byte = UART_BITS_PER_BYTE / baud
        self.air_s_per_byte = 8.0 / (air_kbps * 1000.0)
        self.uart_free_s = {"down": 0.0, "up": 0.0}
        self.air_free_s = 0.0  # half-duplex: one air for both ways
        self.waiting: dict[str, list[tuple[float, int]]] = {"down": [], "up": []}

    def through_s(self, way: str, now_s: float, size: int) -> float | None:
        waiting = [(done_s, n) for done_s, n in self.waiting[way] if done_s > now_s]
        self.waiting[way] = waiting
        if sum(n for _, n in waiting) + size > SIK_BUFFER_BYTES:
            return None
        in_radio_s = max(now_s, self.uart_free_s[way]) + size * self.uart_s_per_byte
        self.uart_free_s[way] = in_radio_s
        on_air_s = max(in_radio_s, self.air_free_s)
        self.air_free_s = on_air_s + (size + AIR_OVERHEAD_BYTES) * self.air_s_per_byte
        waiting.append((self.air_free_s, size))
        return self.air_free_s


@dataclass
class ChannelStats:
    """What the channel did, per direction ("down": master to slave, "up": the reverse)."""

    passed: Counter[str] = field(default_factory=Counter)
    lost: Counter[str] = field(default_factory=Counter)
    in_outage: Counter[str] = field(default_factory=Counter)
    delayed: Counter[str] = field(default_factory=Counter)
    delay_ms_sum: Counter[str] = field(default_factory=Counter)
    over_bandwidth: Counter[str] = field(default_factory=Counter)
    bytes: Counter[str] = field(default_factory=Counter)  # of the frames that passed
    # Each frame's time from the companion to the other, in simulated ms.
    delays_ms: dict[str, list[float]] = field(default_factory=lambda: {"down": [], "up": []})
    first_s: float | None = None  # the drones' clock, first and last read
    last_s: float = 0.0

    def as_dict(self) -> dict[str, object]:
        span_s = self.last_s - (self.first_s or 0.0)
        return {
            "passed": dict(self.passed),
            "lost_at_random": dict(self.lost),
            "lost_in_outages": dict(self.in_outage),
            "lost_over_bandwidth": dict(self.over_bandwidth),
            "mean_delay_ms": {
                k: round(self.delay_ms_sum[k] / n, 2) for k, n in self.delayed.items() if n
            },
            "p99_through_ms": {
                k: round(float(np.percentile(v, 99)), 2) for k, v in self.delays_ms.items() if v
            },
            "bytes": dict(self.bytes),
            "bytes_per_s": (
                {k: round(n / span_s, 1) for k, n in self.bytes.items()} if span_s > 0 else None
            ),
        }


class RadioChannel:
    """The relay: ``run()`` forwards until ``stop()``."""

    def __init__(self, listen_port: int, to: tuple[str, int], faults: Faults, seed: int) -> None:
        self.faults = faults
        self.rng = random.Random(seed)
        self.sik = SikLink(faults.baud, faults.air_kbps) if faults.baud else None
        self.stats = ChannelStats()
        self.sim_time_s = 0.0
        self.stopping = False
        self.master_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.master_side.bind(("127.0.0.1", listen_port))
        self.slave_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.slave_side.connect(to)
        self.master_addr: tuple[str, int] | None = None
        self._clock = mavlink.MAVLink(None)
        self._clock.robust_parsing = True
        self._queue: list[tuple[float, int, str, bytes]] = []  # (due sim s, order, way, data)
        self._order = 0
        self._last_due = {"down": 0.0, "up": 0.0}
        self.selector = selectors.DefaultSelector()
        self.selector.register(self.master_side, selectors.EVENT_READ, "down")
        self.selector.register(self.slave_side, selectors.EVENT_READ, "up")

    def stop(self) -> None:
        self.stopping = True

    def run(self) -> None:
        while not self.stopping:
            # Frames waiting for the clock: look again after a slice of the simulated time
            # between two telemetry messages.
            timeout = RELEASE_POLL_S if self._queue else 0.05
            for key, _ in self.selector.select(timeout):
                while self._receive(key.fileobj, key.data):
                    pass
            self._release()

    def _receive(self, sock: socket.socket, way: str) -> bool:
        """Take one datagram waiting on ``sock``; False when none is. Each turn reads a
        socket dry, so that a busy machine loses no frame to a full socket buffer unseen:
        only the channel's own faults lose frames, and they are counted."""
        try:
            data, addr = sock.recvfrom(MAX_DATAGRAM, socket.MSG_DONTWAIT)
        except BlockingIOError:
            return False
        except OSError:
            return False  # nobody listening yet on the far side: as a radio, nothing is owed
        if way == "down":
            self.master_addr = addr
        else:
            self._read_clock(data)
        f = self.faults
        if any(o.covers(self.sim_time_s) for o in f.outages):
            self.stats.in_outage[way] += 1
            return True
        if self.rng.random() < f.loss:
            self.stats.lost[way] += 1
            return True
        delay_ms = f.latency_ms + self.rng.uniform(-f.jitter_ms, f.jitter_ms)
        # Before the drones' clock is first read there is no time to delay by: the first
        # frames pass at once (the slave answers only once it has heard from the master).
        known = self.sim_time_s > 0.0
        now_s = self.sim_time_s
        sent_s = now_s
        if self.sik is not None and known:
            through_s = self.sik.through_s(way, now_s, len(data))
            if through_s is None:
                self.stats.over_bandwidth[way] += 1
                return True
            sent_s = through_s
        due = max(sent_s + (delay_ms / 1000.0 if known else 0.0), self._last_due[way])
        self._last_due[way] = due
        self.stats.delayed[way] += 1
        self.stats.delay_ms_sum[way] += delay_ms
        if known:  # the whole way through: UART, the queue for the air, the latency
            self.stats.delays_ms[way].append((due - now_s) * 1000.0)
        self._order += 1
        heapq.heappush(self._queue, (due, self._order, way, data))
        return True

    def _read_clock(self, data: bytes) -> None:
        for msg in self._clock.parse_buffer(data) or []:
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None:
                self.sim_time_s = max(self.sim_time_s, boot_ms / 1000.0)
                if self.stats.first_s is None:
                    self.stats.first_s = self.sim_time_s
                self.stats.last_s = self.sim_time_s

    def _release(self) -> None:
        while self._queue and self._queue[0][0] <= self.sim_time_s:
            _, _, way, data = heapq.heappop(self._queue)
            try:
                if way == "down":
                    self.slave_side.send(data)
                elif self.master_addr is not None:
                    self.master_side.sendto(data, self.master_addr)
            except OSError:
                continue
            self.stats.passed[way] += 1
            self.stats.bytes[way] += len(data)

    def close(self) -> None:
        self.selector.close()
        self.master_side.close()
        self.slave_side.close()
