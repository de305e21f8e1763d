"""The three processes over real sockets: flightsim sitl, mav-slave and mav-master fly."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import select
import signal
import socket
import threading
import time
from pathlib import Path

import pytest
import truth
from blocking import blocker
from mav_client import SimLink
from processes import PORTS, make_key, master_fly, sitl, slave
from pymavlink import mavutil

from mav_common.geo import GeoOrigin
from mav_common.protocol import VELOCITY_YAW_RATE_MASK
from mav_common.signed_link import load_key, open_link
from mav_master.cli import main as master_main
from mav_master.config import load_master

ML = mavutil.mavlink
GOAL = (8.0, 4.0)
GOAL_RADIUS_M = load_master().mission.goal_radius_m


@pytest.fixture
def stack(tmp_path):
    """The SITL and the slave, running; yields (workdir, key file, sitl, slave)."""
    key = make_key(tmp_path)
    sim = sitl(tmp_path)
    relay = slave(tmp_path, key)
    yield tmp_path, key, sim, relay
    relay.stop()
    sim.stop()


@pytest.mark.slow
def test_the_scripted_master_delivers_the_object_to_the_goal(stack) -> None:
    """By the truth log, the object reaches the goal radius, give or take the estimate's error;
    every link logs."""
    workdir, key, sim, relay = stack
    master = master_fly(workdir, key, "--goal", f"{GOAL[0]},{GOAL[1]}")
    assert master.wait(180) == 0, master.text
    code, out = relay.stop(), relay.text
    assert code == 0
    sim.stop()
    rows = truth.rows(workdir / "truth.csv")
    best = truth.closest_carried_m(rows, GOAL)
    assert best < GOAL_RADIUS_M + truth.ESTIMATE_ERROR_M, f"the object came within {best:.2f} m"
    assert rows[-1]["v1_armed"] == "0" and rows[-1]["v2_armed"] == "0"
    for name in (
        "vehicle1",
        "vehicle2",
        "master-autopilot",
        "master-radio",
        "slave-autopilot",
        "slave-radio",
    ):
        tlog = workdir / "tlogs" / f"{name}.tlog"
        log = mavutil.mavlink_connection(str(tlog))
        assert log.recv_match(type="HEARTBEAT") is not None, name
    master_stats = json.loads((workdir / "master.json").read_text())
    slave_stats = json.loads((workdir / "slave.json").read_text())
    assert master_stats["delivered"] and master_stats["decisions"] > 5
    assert master_stats["cpu_per_decision_us"] > 0 and slave_stats["cpu_per_command_us"] > 0
    # Each companion's CPU by where it went: every part was busy, and they add up.
    for stats, parts in (
        (
            master_stats,
            {"parse autopilot", "parse radio", "signature checks", "ekf drone 1", "ekf drone 2"}
            | {"decision", "sign and send"},
        ),
        (
            slave_stats,
            {"parse radio", "signature checks", "command checks", "telemetry forwarding"},
        ),
    ):
        cpu = stats["cpu"]
        assert all(cpu["parts_s"][p] > 0 for p in parts), cpu
        assert sum(cpu["parts_s"].values()) == pytest.approx(cpu["cpu_s"])
        assert cpu["span_s"] > 10 and 0 < cpu["core_percent"] < 100
    assert slave_stats["relayed"]["SET_POSITION_TARGET_LOCAL_NED"] > 10
    assert slave_stats["dropped"] == {}
    # Replaying the master's own logs re-derives its decisions from the same telemetry.
    logs = [str(workdir / "tlogs" / f"master-{link}.tlog") for link in ("autopilot", "radio")]
    out = workdir / "replay"
    args = ["replay", *logs, "--policy", "scripted", "--goal", f"{GOAL[0]},{GOAL[1]}"]
    assert master_main([*args, "--out", str(out)]) == 0
    with open(out / "states.csv", newline="") as fh:
        states = list(csv.DictReader(fh))
    assert {r["sysid"] for r in states} == {"1", "2"}
    assert min(float(r["d_m"]) for r in states) < 1.5


def _velocity(mav, sysid: int = 2) -> None:
    mav.set_position_target_local_ned_send(
        0, sysid, 1, ML.MAV_FRAME_LOCAL_NED, VELOCITY_YAW_RATE_MASK, *(0, 0, 0), 2.0, *[0] * 7
    )


def test_a_forged_or_unsigned_command_does_not_move_drone_2(stack) -> None:
    workdir, key, _, relay = stack
    drone2 = SimLink(2)
    drone2.take_off(5.0)
    drone2.wait_altitude(4.7, 5.3, 20.0)
    assert drone2.command(ML.MAV_CMD_DO_SET_MODE, 1, 4) == ML.MAV_RESULT_ACCEPTED
    right_key = load_key(key)

    def radio(sysid: int, compid: int, key_bytes: bytes | None):
        link = open_link(f"udpout:127.0.0.1:{PORTS.radio}", sysid, compid, "forger")
        if key_bytes is not None:
            link.setup_signing(key_bytes, sign_outgoing=True)
        return link

    unsigned = radio(1, 191, None)
    wrong_key = radio(1, 191, bytes(32))
    other_sender = radio(7, 191, right_key)
    genuine = radio(1, 191, right_key)
    genuine.mav.heartbeat_send(18, 8, 0, 0, 0)

    def pause(seconds: float) -> None:
        """Let simulated time pass, the genuine master's heartbeat keeping the failsafe off."""
        t0 = drone2.sim_time_s
        next_beat = t0
        while drone2.sim_time_s < t0 + seconds:
            if drone2.sim_time_s >= next_beat:
                genuine.mav.heartbeat_send(18, 8, 0, 0, 0)
                next_beat = drone2.sim_time_s + 0.5
            drone2.recv()

    recorded = genuine.mav.set_position_target_local_ned_encode(
        0, 2, 1, ML.MAV_FRAME_LOCAL_NED, VELOCITY_YAW_RATE_MASK, 0, 0, 0, 2.0, 0, 0, 0, 0, 0, 0, 0
    )
    recorded_frame = recorded.pack(genuine.mav)  # signed with the right key
    genuine.write(recorded_frame)  # accepted once: the drone moves until GUID_TIMEOUT stops it
    drone2.wait_groundspeed(1.5, 2.5, 3.0)
    pause(12.0)  # stopped, and the stop's overshoot and the object's swing settled
    start = drone2.wait_message("LOCAL_POSITION_NED", 2.0)
    for _ in range(8):
        for forger in (unsigned, wrong_key, other_sender):
            _velocity(forger.mav)
        genuine.write(recorded_frame)  # the same signed frame again: a replay
        pause(0.5)
    here = drone2.last["LOCAL_POSITION_NED"]
    assert math.hypot(here.x - start.x, here.y - start.y) < 0.5, "a forged command moved it"
    # The genuine master, signing afresh, does move it: the test can tell.
    for _ in range(8):
        _velocity(genuine.mav)
        pause(0.5)
    there = drone2.last["LOCAL_POSITION_NED"]
    assert there.x - here.x > 3.0
    relay.stop()
    dropped = json.loads((workdir / "slave.json").read_text())["dropped"]
    assert dropped.get("unsigned", 0) >= 8
    assert dropped.get("wrong key", 0) >= 8
    assert dropped.get("other sender", 0) >= 8
    assert dropped.get("replayed or stale timestamp", 0) >= 8


@pytest.mark.slow
def test_killing_the_master_makes_the_slave_hold_then_land(stack) -> None:
    workdir, key, _, relay = stack
    master = master_fly(workdir, key, "--goal", "30,0")
    master.wait_for("t = ", 120.0)  # the first decision: both airborne
    watcher = SimLink(2)
    master.proc.send_signal(signal.SIGKILL)
    master.wait(10)
    fs = load_master().mission  # the slave's FS_TIMEOUT is a few seconds; give it room
    # Read on from the kill, not from the present: on a busy machine this client may fall
    # behind the few seconds drone 2 holds before it lands.
    brake = watcher.wait_message("HEARTBEAT", 15.0, lambda m: m.custom_mode == 17, fresh=False)
    assert brake is not None
    watcher.wait_message("HEARTBEAT", 20.0, lambda m: m.custom_mode == 9, fresh=False)
    watcher.wait_armed(False, 60.0 + fs.takeoff_alt_m / 0.5)
    relay.stop()
    out = relay.text
    assert "master silent, holding" in out and "landing" in out


@pytest.mark.slow
def test_stale_telemetry_from_the_slave_aborts_to_a_hold_then_a_landing(stack) -> None:
    """Killing the slave silences drone 2: the master holds both through what may be an
    outage, then gives up on it when drone 2's relay would land it, lands its own drone
    then, and exits 3."""
    workdir, key, sim, relay = stack
    master = master_fly(workdir, key, "--goal", "30,0")
    master.wait_for("t = ", 120.0)
    relay.proc.send_signal(signal.SIGKILL)
    assert master.wait(120) == 3
    since = re.search(r"drone 2 unheard since t = ([0-9.]+) s", master.text)
    assert since is not None, master.text
    assert "abort: radio link to drone 2 lost: unheard for more than 8 s" in master.text
    watcher = SimLink(1)
    watcher.wait_armed(False, 60.0)
    watcher.close()
    sim.stop()
    log = mavutil.mavlink_connection(str(workdir / "tlogs" / "vehicle1.tlog"))
    modes, land_s = [], None
    while (msg := log.recv_match(type=["HEARTBEAT", "ATTITUDE"])) is not None:
        if msg.get_srcSystem() != 1:
            continue
        if msg.get_type() == "ATTITUDE":
            now_s = msg.time_boot_ms / 1000.0
        elif not modes or modes[-1] != msg.custom_mode:
            modes.append(msg.custom_mode)
            land_s = now_s if msg.custom_mode == 9 else land_s
    assert modes[-1] == 9 and 4 in modes, f"drone 1 went through modes {modes}"
    radio_lost_land_s = load_master().mission.radio_lost_land_s
    assert land_s >= float(since[1]) + radio_lost_land_s - 1.0, (since[1], land_s)


def _udp_ports_of(pid: int) -> list[int]:
    """The local UDP ports of process ``pid``'s sockets (from /proc, as ``ss -unp`` reads)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except FileNotFoundError:  # a file the process closed while we listed its fds
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            ports.append(int(fields[1].split(":")[1], 16))
    return ports


def _radio_port(master) -> int:
    """The master's radio socket's local port, once its first send has bound it."""
    for _ in range(100):
        ports = _udp_ports_of(master.proc.pid)
        if ports:
            (port,) = ports
            return port
        time.sleep(0.1)
    raise AssertionError("the master's radio socket never sent")


@pytest.mark.slow
def test_a_master_without_torch_flies_the_shipped_policy_and_delivers(
    stack, tmp_path, monkeypatch
) -> None:
    """The master companion's install has no torch: with it unimportable, ``fly`` flies the
    shipped policy from its flight form and delivers the object."""
    workdir, key, sim, relay = stack
    site = tmp_path / "no-torch"
    site.mkdir()
    banner = "print('torch is unimportable in this interpreter', flush=True)\n"
    (site / "sitecustomize.py").write_text(blocker(("torch",)) + banner)
    monkeypatch.setenv("PYTHONPATH", str(site))
    master = master_fly(workdir, key, "--policy", "default", "--goal", f"{GOAL[0]},{GOAL[1]}")
    assert master.wait(180) == 0, master.text
    assert "torch is unimportable" in master.text
    sim.stop()
    best = truth.closest_carried_m(truth.rows(workdir / "truth.csv"), GOAL)
    assert best < GOAL_RADIUS_M + truth.ESTIMATE_ERROR_M, f"the object came within {best:.2f} m"


class SerialBridge:
    """A pseudo-terminal whose far end is a SITL's TCP port: to the companion it is a flight
    controller's serial port, opened with pymavlink's ``DEVICE,BAUD``. A pseudo-terminal
    ignores the baud rate, so the bridge measures each direction against it, frame by frame,
    on the SITL's clock (what it sends says it): a frame beyond ``baud`` / 10 bytes a second
    of it, and a UART_BUFFER_BYTES buffer, is one a UART would overrun, and is counted in
    ``dropped``. Every byte is passed on, so that the count is the test's to judge."""

    UART_BUFFER_BYTES = 1024

    def __init__(self, tcp_port: int, baud: int) -> None:
        self._pty, far = os.openpty()
        self.device = os.ttyname(far)
        self._far = far  # held open, so the line stays up between the companion's opens
        self._tcp = socket.create_connection(("127.0.0.1", tcp_port))
        self.bytes_per_s = baud / 10.0  # 8N1
        self._clock = mavutil.mavlink.MAVLink(None)  # the SITL's frames, read for their time
        self._clock.robust_parsing = True
        self._down = mavutil.mavlink.MAVLink(None)  # the companion's frames, to count them
        self._down.robust_parsing = True
        self.first_s: float | None = None
        self.now_s = 0.0
        self.passed = {"up": 0, "down": 0}  # up: to the companion; down: to the autopilot
        self.dropped = {"up": 0, "down": 0}
        self._room = dict.fromkeys(self.passed, float(self.UART_BUFFER_BYTES))
        self._last_s = dict.fromkeys(self.passed, 0.0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _carry(self, way: str, size: int) -> None:
        """One frame of ``size`` bytes through the UART at the SITL's present: its capacity
        since the last frame, at baud / 10 a second of the SITL's clock, held at most
        UART_BUFFER_BYTES ahead (what it could not carry while idle is not owed later); a
        frame beyond it is counted as dropped, as a UART overrun would lose it."""
        elapsed_s = self.now_s - self._last_s[way]
        self._last_s[way] = self.now_s
        room = min(self.UART_BUFFER_BYTES, self._room[way] + self.bytes_per_s * elapsed_s)
        if size > room:
            self.dropped[way] += size
            self._room[way] = room
            return
        self._room[way] = room - size
        self.passed[way] += size

    def _pump(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._pty, self._tcp], [], [], 0.1)
            if self._pty in ready:
                data = os.read(self._pty, 4096)
                for msg in self._down.parse_buffer(data) or []:
                    self._carry("down", len(msg.get_msgbuf()))
                self._tcp.sendall(data)
            if self._tcp in ready:
                data = self._tcp.recv(4096)
                if not data:
                    return
                # Frame by frame at each one's own time: a chunk read late spans its frames'.
                for msg in self._clock.parse_buffer(data) or []:
                    self._read_clock(msg)
                    self._carry("up", len(msg.get_msgbuf()))
                os.write(self._pty, data)

    def _read_clock(self, msg: mavutil.mavlink.MAVLink_message) -> None:
        """The SITL's time: a stream's time_boot_ms, or its TIMESYNC request's ts1 (ns), which
        comes before any stream is asked for."""
        if msg.get_type() == "TIMESYNC" and msg.tc1 == 0:
            t_s = msg.ts1 / 1e9
        elif hasattr(msg, "time_boot_ms"):
            t_s = msg.time_boot_ms / 1000.0
        else:
            return
        if self.first_s is None:
            self.first_s = t_s
            self._last_s = dict.fromkeys(self._last_s, t_s)
        self.now_s = max(self.now_s, t_s)

    def rate_bytes_per_s(self, way: str) -> float:
        return self.passed[way] / max(self.now_s - (self.first_s or 0.0), 1e-9)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._tcp.close()
        os.close(self._pty)
        os.close(self._far)


@pytest.mark.slow
@pytest.mark.parametrize("baud", [57600, 921600])
def test_the_master_flies_its_drone_over_a_serial_port(stack, baud: int) -> None:
    """The master companion on a flight controller's UART (``--autopilot DEVICE,BAUD``), as on
    a Raspberry Pi: the SITL's drone 1 behind a pseudo-terminal held to the baud rate; the
    mission takes off, delivers and lands, and what it asked for fits the UART: nothing is
    dropped either way."""
    workdir, key, sim, relay = stack
    bridge = SerialBridge(int(PORTS.autopilot(0).rsplit(":", 1)[1]), baud)
    try:
        master = master_fly(workdir, key, "--autopilot", f"{bridge.device},{baud}")
        assert master.wait(180) == 0, master.text
        assert "goal reached" in master.text and "both landed and disarmed" in master.text
    finally:
        bridge.close()
    assert bridge.dropped == {"up": 0, "down": 0}, (bridge.dropped, bridge.passed)
    assert bridge.rate_bytes_per_s("up") <= baud / 10.0
    sim.stop()
    best = truth.closest_carried_m(truth.rows(workdir / "truth.csv"), GOAL)
    assert best < GOAL_RADIUS_M + truth.ESTIMATE_ERROR_M, f"the object came within {best:.2f} m"


@pytest.mark.slow
def test_forged_telemetry_up_the_radio_link_is_refused_and_the_mission_delivers(stack) -> None:
    """The attack on the uplink: a second ground station reads drone 2's real GPS and, for
    each fix, sends eight copies 12 m east into the master's radio socket, as drone 2's
    autopilot. The master refuses them (they are not signed with the link's key), delivers
    the object by the truth log, and counts what it dropped."""
    workdir, key, sim, relay = stack
    master = master_fly(workdir, key, "--goal", f"{GOAL[0]},{GOAL[1]}")
    master.wait_for("waiting for both drones", 60.0)
    port = _radio_port(master)
    spy = SimLink(2)
    forger = mavutil.mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    home = None
    forged = 0
    while master.proc.poll() is None:
        msg = spy.recv()
        if msg.get_type() != "GPS_RAW_INT" or msg.fix_type < 3:
            continue
        home = home or GeoOrigin(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
        n, e, d = home.to_ned(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
        lat, lon, alt = home.to_geodetic(n, e + 12.0, d)
        fake = forger.gps_raw_int_encode(
            msg.time_usec, 3, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
            msg.eph, msg.epv, msg.vel, msg.cog, msg.satellites_visible,
        )  # fmt: skip
        for _ in range(8):
            out.sendto(fake.pack(forger), ("127.0.0.1", port))
            forged += 1
    assert master.wait(10) == 0, master.text
    sim.stop()
    best = truth.closest_carried_m(truth.rows(workdir / "truth.csv"), GOAL)
    assert best < GOAL_RADIUS_M + truth.ESTIMATE_ERROR_M, f"the object came within {best:.2f} m"
    dropped = json.loads((workdir / "master.json").read_text())["radio_dropped"]
    # Those sent after the master's last read are never counted: most are.
    assert forged > 100 and dropped.get("unsigned", 0) >= forged // 2, (forged, dropped)
