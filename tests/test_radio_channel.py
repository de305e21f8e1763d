"""``flightsim radio``'s channel over real UDP sockets: seeded loss, latency and outages, in
both directions, with the frames' bytes untouched.

Nothing here waits for quiet on the wall clock: a test reads until the frames it expects have
come, and tells "nothing else came" by a frame sent after the others, since the channel keeps
each direction in order; what the channel has done so far, it says in its stats."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.radio_channel import SIK_BUFFER_BYTES, Faults, Outage, RadioChannel, SikLink


class Ends:
    """A master socket sending into the channel, and a slave socket behind it."""

    def __init__(self, faults: Faults, seed: int = 3) -> None:
        self.slave = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.slave.bind(("127.0.0.1", 0))
        self.slave.settimeout(0.5)
        self.channel = RadioChannel(0, self.slave.getsockname(), faults, seed)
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


WALL_BACKSTOP_S = 30.0  # only a channel that has stopped forwarding takes this long


def _read(sock: socket.socket, count: int) -> list[bytes]:
    """The next ``count`` frames to arrive on ``sock``."""
    sock.settimeout(WALL_BACKSTOP_S)
    return [sock.recvfrom(65535)[0] for _ in range(count)]


def _until_marker(send, sock: socket.socket) -> list[bytes]:
    """Send markers (``send(frame)``) until one comes through ``sock``: the frames that came
    before it, which are all that will come of those sent before it."""
    sock.settimeout(0.05)
    got: list[bytes] = []
    for k in range(int(WALL_BACKSTOP_S / 0.05)):
        send(b"marker %d" % k)
        try:
            while not (frame := sock.recvfrom(65535)[0]).startswith(b"marker"):
                got.append(frame)
            return got
        except TimeoutError:
            continue
    raise AssertionError("no marker came through the channel")


def _until(done, what: str) -> None:
    """Wait for the channel (a thread here) to have done something, by its own stats."""
    end = time.monotonic() + WALL_BACKSTOP_S
    while not done():
        assert time.monotonic() < end, f"the channel never {what}"
        time.sleep(0.001)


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
    assert _until_marker(ends.master.send, ends.slave) == frames
    slave_port = ends.channel.slave_side.getsockname()
    ends.slave.sendto(b"reply", slave_port)
    assert _until_marker(lambda f: ends.slave.sendto(f, slave_port), ends.master) == [b"reply"]


def test_loss_is_seeded_and_near_its_probability(ends_factory) -> None:
    counts = []
    for seed in (3, 3, 4):
        ends = ends_factory(Faults(loss=0.2), seed=seed)
        for i in range(200):  # fewer than a socket's buffer holds unread
            ends.master.send(i.to_bytes(2, "big"))
        counts.append(_until_marker(ends.master.send, ends.slave))
    assert counts[0] == counts[1] and counts[0] != counts[2]
    assert 130 < len(counts[0]) < 190  # 160 expected


def _clock_until(ends: Ends, boot_ms: int, got) -> int:
    """Run the drones' clock (telemetry up, 10 ms of it every 5 ms of wall time) from
    ``boot_ms`` until ``got()`` holds; the clock's last reading."""
    slave_port = ends.channel.slave_side.getsockname()
    while not got():
        boot_ms += 10
        assert boot_ms < 1000 * WALL_BACKSTOP_S, "the frames never came"
        ends.slave.sendto(_telemetry(boot_ms), slave_port)
        time.sleep(0.005)
    return boot_ms


def _arrived(sock: socket.socket, count: int) -> list[bytes]:
    """Frames on ``sock`` (not telemetry sent up), read as they come, until ``count``."""
    frames: list[bytes] = []
    sock.settimeout(0.0)

    def got() -> bool:
        try:
            while True:
                frames.append(sock.recvfrom(65535)[0])
        except BlockingIOError:
            return len(frames) >= count

    return frames, got


def test_latency_holds_each_frame_until_the_drones_clock_moves_on_by_it(ends_factory) -> None:
    """Whatever the SITL's pace on this machine: a frame sent down at 10 s of the drones'
    clock comes out once their telemetry says 11 s (1 s of latency), not before, and the
    channel says it delayed it by 1000 ms of simulated time."""
    ends = ends_factory(Faults(latency_ms=1000.0))
    ends.slave.sendto(_telemetry(10_000), ends.channel.slave_side.getsockname())
    _until(lambda: ends.channel.sim_time_s == 10.0, "read the clock at 10 s")
    ends.master.send(b"x")
    frames, got = _arrived(ends.slave, 1)
    _clock_until(ends, 10_000, got)
    assert frames == [b"x"]
    assert 11.0 <= ends.channel.sim_time_s < 11.1, ends.channel.sim_time_s
    assert ends.channel.stats.as_dict()["mean_delay_ms"]["down"] == 1000.0


def test_an_outage_cuts_both_ways_from_its_start_on_simulated_time(ends_factory) -> None:
    """The channel's clock is the drones' telemetry: frames pass until a frame stamped 10 s
    arrives, none from then until 12 s, and all again after."""
    ends = ends_factory(Faults(outages=(Outage(10.0, 2.0),)))
    slave_port = ends.channel.slave_side.getsockname()
    stats = ends.channel.stats
    ends.master.send(b"hello")  # the channel learns the master's address
    assert _read(ends.slave, 1) == [b"hello"]
    before = _telemetry(9_000)
    ends.slave.sendto(before, slave_port)
    assert _read(ends.master, 1) == [before]
    ends.slave.sendto(_telemetry(10_500), slave_port)  # in the outage: lost, clock moves on
    _until(lambda: stats.in_outage["up"] == 1, "lost the frame stamped 10.5 s")
    ends.master.send(b"during")
    _until(lambda: stats.in_outage["down"] == 1, "lost the frame sent in the outage")
    after = _telemetry(12_100)
    ends.slave.sendto(after, slave_port)
    assert _read(ends.master, 1) == [after]  # the first up since 9 s: 10.5 s was lost
    ends.master.send(b"after")
    assert _read(ends.slave, 1) == [b"after"]  # the first down since "hello"
    assert stats.as_dict()["lost_in_outages"] == {"up": 1, "down": 1}


def test_jitter_delays_frames_but_keeps_their_order(ends_factory) -> None:
    """A radio link is a stream: 100 ± 90 ms of jitter never lets a frame overtake another,
    which MAVLink 2 signing would refuse as a replay."""
    ends = ends_factory(Faults(latency_ms=100.0, jitter_ms=90.0))
    ends.slave.sendto(_telemetry(1_000), ends.channel.slave_side.getsockname())
    _until(lambda: ends.channel.sim_time_s == 1.0, "read the clock at 1 s")
    sent = [i.to_bytes(2, "big") for i in range(100)]
    for f in sent:
        ends.master.send(f)
    frames, got = _arrived(ends.slave, len(sent))
    _clock_until(ends, 1_000, got)
    assert frames == sent
    assert 10.0 < ends.channel.stats.as_dict()["mean_delay_ms"]["down"] < 190.0


def test_a_sik_radio_loses_a_burst_beyond_its_buffer_and_paces_the_rest(ends_factory) -> None:
    """With --baud 57600: 40 frames of 200 bytes sent down at one instant of the drones'
    clock: what fits the radio's buffer (SIK_BUFFER_BYTES) goes, in order, each once the
    clock has moved on by its time on the UART and the air; the rest is lost and counted."""
    ends = ends_factory(Faults(baud=57600))
    ends.slave.sendto(_telemetry(5_000), ends.channel.slave_side.getsockname())
    _until(lambda: ends.channel.sim_time_s == 5.0, "read the clock at 5 s")
    sent = [i.to_bytes(2, "big") * 100 for i in range(40)]
    for f in sent:
        ends.master.send(f)
    fit = SIK_BUFFER_BYTES // 200
    stats = ends.channel.stats
    _until(lambda: stats.over_bandwidth["down"] == len(sent) - fit, "lost the overflow")
    frames, got = _arrived(ends.slave, fit)
    end_ms = _clock_until(ends, 5_000, got)
    assert frames == sent[:fit]
    # 10 frames of 200 bytes: 0.35 s through a 57600-baud UART, the last one's air after it.
    assert end_ms >= 5_000 + 1000 * fit * 200 * 10 / 57600
    assert stats.as_dict()["p99_through_ms"]["down"] > 300.0


def _offer(sik: SikLink, rates: dict[str, float], size: int, seconds: float) -> dict:
    """Frames of ``size`` bytes offered each way at ``rates`` (frames/s of simulated time)
    for ``seconds``: per way, those through and the bytes a second that got through."""
    events = sorted(
        (k / rate, way) for way, rate in rates.items() for k in range(int(seconds * rate))
    )
    through = {way: [] for way in rates}
    for t_s, way in events:
        done_s = sik.through_s(way, t_s, size)
        if done_s is not None:
            through[way].append(done_s - t_s)
    return {
        way: {"passed": len(d), "bytes_per_s": len(d) * size / seconds, "worst_s": max(d)}
        for way, d in through.items()
    }


def test_a_57600_baud_sik_radio_carries_what_fits_and_loses_what_does_not() -> None:
    """5.0 kB/s up passes whole, each frame within 0.3 s; 8 kB/s up is held to the UART's
    5.76 kB/s, the rest lost; 3.5 kB/s each way, which either way alone fits, overfills the
    half-duplex air (64 kbit/s with each packet's overhead) and loses frames."""
    fits = _offer(SikLink(57600, 64.0), {"up": 100.0}, 50, 20.0)["up"]
    assert fits["passed"] == 2000 and fits["worst_s"] < 0.3
    flood = _offer(SikLink(57600, 64.0), {"up": 160.0}, 50, 20.0)["up"]
    # What the UART carried in the 20 s, and what still waited in the radio's buffer.
    assert 5400 * 20 < flood["passed"] * 50 <= 5760 * 20 + SIK_BUFFER_BYTES
    both = _offer(SikLink(57600, 64.0), {"up": 70.0, "down": 70.0}, 50, 20.0)
    assert sum(w["passed"] for w in both.values()) < 2800
    alone = _offer(SikLink(57600, 64.0), {"up": 70.0}, 50, 20.0)["up"]
    assert alone["passed"] == 1400
