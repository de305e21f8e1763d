"""``flightsim radio``'s channel over real UDP sockets: seeded loss, latency and outages, in
both directions, with the frames' bytes untouched."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.radio import Faults, Outage, RadioChannel


class Ends:
    """A master socket sending into the channel, and a slave socket behind it."""

    def __init__(self, faults: Faults, speedup: float = 1.0, seed: int = 3) -> None:
        self.slave = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.slave.bind(("127.0.0.1", 0))
        self.slave.settimeout(0.5)
        self.channel = RadioChannel(0, self.slave.getsockname(), faults, speedup, seed)
        self.master = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.master.connect(self.channel.master_side.getsockname())
        self.master.settimeout(0.5)
        self.thread = threading.Thread(target=self.channel.run, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.channel.stop()
        self.thread.join(2.0)
        self.channel.close()
        self.master.close()
        self.slave.close()


def _received(sock: socket.socket, quiet_s: float = 0.3) -> list[bytes]:
    out = []
    sock.settimeout(quiet_s)
    while True:
        try:
            out.append(sock.recvfrom(65535)[0])
        except TimeoutError:
            return out


def _telemetry(boot_ms: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    return mav.attitude_encode(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav)


@pytest.fixture
def ends_factory():
    made: list[Ends] = []

    def make(*args, **kwargs) -> Ends:
        made.append(Ends(*args, **kwargs))
        return made[-1]

    yield make
    for ends in made:
        ends.close()


def test_a_clean_channel_passes_every_frame_both_ways_unchanged(ends_factory) -> None:
    ends = ends_factory(Faults())
    frames = [bytes([i]) * 40 for i in range(50)]
    for f in frames:
        ends.master.send(f)
    assert _received(ends.slave) == frames
    ends.slave.sendto(b"reply", ends.channel.slave_side.getsockname())
    assert _received(ends.master) == [b"reply"]


def test_loss_is_seeded_and_near_its_probability(ends_factory) -> None:
    counts = []
    for seed in (3, 3, 4):
        ends = ends_factory(Faults(loss=0.2), seed=seed)
        for i in range(200):  # fewer than a socket's buffer holds unread
            ends.master.send(i.to_bytes(2, "big"))
            if i % 25 == 0:
                time.sleep(0.005)  # paced, so that the channel's own socket keeps up
        counts.append(_received(ends.slave))
    assert counts[0] == counts[1] and counts[0] != counts[2]
    assert 130 < len(counts[0]) < 190  # 160 expected


def test_latency_runs_on_simulated_time(ends_factory) -> None:
    """200 ms of latency at a speed-up of 4 holds each frame 50 ms of wall time."""
    ends = ends_factory(Faults(latency_ms=200.0), speedup=4.0)
    sent = time.monotonic()
    ends.master.send(b"x")
    ends.slave.settimeout(2.0)
    ends.slave.recvfrom(100)
    assert 0.045 < time.monotonic() - sent < 0.5


def test_an_outage_cuts_both_ways_from_its_start_on_simulated_time(ends_factory) -> None:
    """The channel's clock is the drones' telemetry: frames pass until a frame stamped 10 s
    arrives, none from then until 12 s, and all again after."""
    ends = ends_factory(Faults(outages=(Outage(10.0, 2.0),)))
    slave_port = ends.channel.slave_side.getsockname()
    ends.master.send(b"hello")  # the channel learns the master's address
    assert _received(ends.slave) == [b"hello"]
    ends.slave.sendto(_telemetry(9_000), slave_port)
    assert len(_received(ends.master)) == 1
    ends.slave.sendto(_telemetry(10_500), slave_port)  # in the outage: lost, clock moves on
    ends.master.send(b"during")
    assert _received(ends.master) == [] and _received(ends.slave) == []
    ends.slave.sendto(_telemetry(12_100), slave_port)
    ends.master.send(b"after")
    assert _received(ends.slave) == [b"after"] and len(_received(ends.master)) == 1
    stats = ends.channel.stats.as_dict()
    assert stats["lost_in_outages"] == {"up": 1, "down": 1}


def test_jitter_delays_frames_but_keeps_their_order(ends_factory) -> None:
    """A radio link is a stream: 100 ± 90 ms of jitter never lets a frame overtake another,
    which MAVLink 2 signing would refuse as a replay."""
    ends = ends_factory(Faults(latency_ms=100.0, jitter_ms=90.0), speedup=10.0)
    frames = [i.to_bytes(2, "big") for i in range(100)]
    for f in frames:
        ends.master.send(f)
        time.sleep(0.0005)
    assert _received(ends.slave) == frames
