"""The companions, unchanged, against the real ArduCopter SITL: two instances on ArduPilot's
own quad physics (no tether, no object), the slave on drone 2 and the master flying the
shipped policy on drone 1.

These run only where the environment variable ARDUCOPTER names an ArduCopter SITL binary
(built from ArduPilot's source: no package registry ships one); elsewhere they skip, saying
so. Each instance's observer reads its SERIAL1 (TCP 5762 + 10 N) beside the companion on
SERIAL0, on the instance's own clock.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from processes import INSTANCE, make_key
from pymavlink import mavutil

from mav_common.config import PARAMS_DIR
from mav_common.signed_link import open_link
from mav_master.cli import main as master_main
from mav_master.stack.children import Child
from mav_master.stack.ports import FIRMWARE_DEFAULTS

ARDUCOPTER = os.environ.get("ARDUCOPTER")
pytestmark = pytest.mark.skipif(
    not (ARDUCOPTER and os.access(ARDUCOPTER, os.X_OK)),
    reason="ARDUCOPTER does not name an ArduCopter SITL binary (build one from ArduPilot's "
    "source and point ARDUCOPTER at build/sitl/bin/arducopter)",
)
ML = mavutil.mavlink
SPEEDUP = 4
HOME = (-35.363261, 149.165230, 584.0)
DLON_PER_M = 1.0 / (111_320.0 * math.cos(math.radians(HOME[0])))
# ArduPilot's own quad model, its sensors calibrated, the airframe a quad X.
DEFAULTS = ",".join(str(PARAMS_DIR / name) for name in FIRMWARE_DEFAULTS)
WALL_BACKSTOP_S = 900.0  # a hung firmware, not a slow one: every wait below is on its clock


def _instance(sysid: int) -> int:
    return 10 + INSTANCE + sysid  # clear of flightsim's test instances


class Firmware:
    """One arducopter instance, drone ``sysid``, 1 m to its side of the pair's home."""

    def __init__(self, workdir: Path, sysid: int) -> None:
        self.sysid = sysid
        self.folder = workdir / f"arducopter{sysid}"
        self.folder.mkdir()
        lon = HOME[1] + (2 * sysid - 3) * DLON_PER_M
        self.proc = subprocess.Popen(
            [ARDUCOPTER, "--model", "quad", "--speedup", str(SPEEDUP), "-I",
             str(_instance(sysid)), "--sysid", str(sysid), "--defaults", DEFAULTS,
             "--home", f"{HOME[0]},{lon},{HOME[2]},0", "--wipe"],
            cwd=self.folder, stdout=open(self.folder / "out.log", "wb"),  # noqa: SIM115
            stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
        self.serial0 = f"tcp:127.0.0.1:{5760 + 10 * _instance(sysid)}"
        self.observer: mavutil.mavfile | None = None
        self.armed_ever = self.armed = False
        self.time_s = 0.0
        self.ne_m: tuple[float, float] | None = None

    def observe(self) -> None:
        """Connect to SERIAL1 and ask for its clock and its truth (SIMSTATE)."""
        port = 5762 + 10 * _instance(self.sysid)
        deadline = time.monotonic() + 30.0
        while self.observer is None:
            try:
                self.observer = open_link(f"tcp:127.0.0.1:{port}", 250, 190, "observer")
            except Exception:
                assert time.monotonic() < deadline, f"no SERIAL1 on {port}"
                time.sleep(0.2)
        for msg_id, interval_us in ((ML.MAVLINK_MSG_ID_SIMSTATE, 2e5), (2, 2e5)):
            self.observer.mav.command_long_send(
                self.sysid, 1, ML.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us,
                0, 0, 0, 0, 0,
            )  # fmt: skip

    def read(self) -> None:
        while (msg := self.observer.recv_match(blocking=False)) is not None:
            if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != 1:
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                self.armed = bool(msg.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED)
                self.armed_ever |= self.armed
            elif kind == "SYSTEM_TIME":
                self.time_s = msg.time_boot_ms / 1000.0
            elif kind == "SIMSTATE":
                north_m = (msg.lat / 1e7 - HOME[0]) * 111_320.0
                self.ne_m = (north_m, (msg.lng / 1e7 - HOME[1]) / DLON_PER_M)

    def stop(self) -> None:
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()


@pytest.fixture
def pair(tmp_path):
    drones = [Firmware(tmp_path, 1), Firmware(tmp_path, 2)]
    yield drones
    for drone in drones:
        drone.stop()


def _companions(tmp_path: Path, pair: list[Firmware], goal: tuple[float, float]):
    key = make_key(tmp_path)
    radio = f"{14800 + 10 * INSTANCE}"
    slave = Child.start(
        "mav-slave", "mav_slave.cli",
        ["--autopilot", pair[1].serial0, "--listen", f"udpin:0.0.0.0:{radio}", "--key-file",
         str(key), "--tlog", str(tmp_path), "--stats", str(tmp_path / "slave.json")],
    )  # fmt: skip
    slave.wait_for("mav-slave: relaying", 30.0)
    master = Child.start(
        "mav-master fly", "mav_master.cli",
        ["fly", "--policy", "default", "--autopilot", pair[0].serial0, "--slave",
         f"udpout:127.0.0.1:{radio}", "--key-file", str(key), "--goal", f"{goal[0]},{goal[1]}",
         "--tlog", str(tmp_path), "--stats", str(tmp_path / "master.json")],
    )  # fmt: skip
    for drone in pair:
        drone.observe()
    return slave, master


def _watch(pair: list[Firmware], until, what: str, timeout_s: float) -> None:
    """Read both observers until ``until()``; ``timeout_s`` of drone 1's clock."""
    start_s, deadline = None, time.monotonic() + WALL_BACKSTOP_S
    while not until():
        for drone in pair:
            drone.read()
        start_s = pair[0].time_s if start_s is None or pair[0].time_s == 0 else start_s
        if pair[0].time_s - start_s > timeout_s or time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s (drone 1's clock): {what}")
        time.sleep(0.01)


def _both_down(pair: list[Firmware]) -> bool:
    return all(d.armed_ever and not d.armed for d in pair)


@pytest.mark.slow(minutes=3)
def test_the_companions_deliver_on_the_real_firmware_and_land_both(tmp_path, pair) -> None:
    """The shipped policy flies the pair to a goal 15 N 5 E on ArduCopter itself: the master
    reports the delivery, the pair's true midpoint (SIMSTATE) came within the goal radius,
    and both drones land and disarm."""
    goal, best_m = (15.0, 5.0), math.inf
    slave, master = _companions(tmp_path, pair, goal)
    try:

        def done() -> bool:
            nonlocal best_m
            if all(d.ne_m for d in pair) and all(d.armed for d in pair):
                mid = [(a + b) / 2 for a, b in zip(pair[0].ne_m, pair[1].ne_m, strict=True)]
                best_m = min(best_m, math.dist(mid, goal))
            return master.proc.poll() is not None and not any(d.armed for d in pair)

        _watch(pair, done, "the mission to end with both disarmed", 400.0)
        assert master.wait(30) == 0, master.text
        assert "goal reached" in master.text and "both landed and disarmed" in master.text
    finally:
        slave.stop()
    assert best_m < 0.4 + 0.3, f"the pair's midpoint came within {best_m:.2f} m"


@pytest.mark.slow(minutes=3)
def test_the_master_killed_in_flight_brings_both_down_on_the_real_firmware(tmp_path, pair) -> None:
    """The master killed after its fifth decision: drone 1's own GCS failsafe lands it, the
    slave's failsafe lands drone 2, and both disarm within 60 s of drone 1's clock."""
    slave, master = _companions(tmp_path, pair, (20.0, -10.0))
    try:
        _watch(pair, lambda: master.text.count(" d = ") >= 5, "five decisions", 300.0)
        master.stop(signal.SIGKILL)
        _watch(pair, lambda: _both_down(pair), "both disarmed after the master died", 60.0)
    finally:
        slave.stop()


@pytest.mark.slow(minutes=3)
def test_the_real_firmware_carries_the_object_in_flightsims_world(tmp_path) -> None:
    """``session --ardupilot``: both drones ArduCopter itself, on flightsim's world over the
    JSON physics interface, the object on its tethers: delivered, and set down (the truth
    log)."""
    out = tmp_path / "run"
    code = master_main(
        ["session", "--ardupilot", ARDUCOPTER, "--instance", str(10 + INSTANCE), "--goal",
         "15,5", "--speedup", str(SPEEDUP), "--out", str(out)]
    )  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["outcome"] == "delivered", summary
    assert summary["object_state"] == "set down" and summary["success"]
