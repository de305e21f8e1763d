"""Every way the master aborts ends with the pair down together, by the truth log: both
drones disarmed near each other, the object set down or never lifted, and never dropped.

Each fault is made as a user or a failure would make it, through the real processes: a
ground station's PARAM_SET on one drone, the radio channel stopped, a stream switched off.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from mav_client import SimLink
from processes import PORTS, READY_S, make_key, master_fly, sitl, slave
from pymavlink import mavutil
from truth import came_down_together, rows

from flightsim.sitl.sitl import POLL_EVERY_S
from mav_master.stack.children import Child

ML = mavutil.mavlink
GOAL = "8,4"


@pytest.fixture
def stack(tmp_path):
    """The SITL and the slave, running; yields (workdir, key file, the SITL)."""
    key = make_key(tmp_path)
    sim = sitl(tmp_path)
    relay = slave(tmp_path, key)
    yield tmp_path, key, sim
    relay.stop()
    sim.stop()


def _set_param(sysid: int, name: str, value: float) -> None:
    """PARAM_SET from a ground station, as MAVProxy's ``param set``, read back."""
    gcs = SimLink(sysid, pace=False)
    gcs.drain()
    gcs.conn.mav.param_set_send(sysid, 1, name.encode(), value, ML.MAV_PARAM_TYPE_REAL32)
    echo = gcs.wait_message("PARAM_VALUE", 5.0, lambda m: m.param_id == name, fresh=False)
    assert echo.param_value == pytest.approx(value)
    gcs.close()


def _aborted(master: Child, why: str) -> None:
    assert master.wait(240) == 3, master.text
    assert f"abort: {why}" in master.text, master.text
    assert "abort: both landed and disarmed" in master.text, master.text


def _truth_once_both_disarmed(workdir: Path, sim: Child) -> list[dict[str, str]]:
    """Wait for both drones disarmed, on their own reports; then stop the SITL, so that its
    truth log is whole, and check that the pair came down together."""
    for sysid in (1, 2):
        SimLink(sysid, pace=False).wait_armed(False, 120.0)
    assert sim.stop() == 0, sim.text
    return came_down_together(workdir / "truth.csv")


def test_a_drone_that_would_not_arm_keeps_both_on_the_ground(stack) -> None:
    """Drone 2's pre-arm checks fail (its battery below BATT_ARM_VOLT): the master waits for
    its readiness to arm until mission.arm_ready_timeout_s, saying its PreArm text, then
    gives up naming it; neither drone is ever armed."""
    workdir, key, sim = stack
    _set_param(2, "BATT_ARM_VOLT", 50.0)
    master = master_fly(workdir, key, "--goal", GOAL)
    assert master.wait(240) == 3, master.text
    assert "drone 2: PreArm: Battery 1 below minimum arming voltage" in master.text
    assert "abort: not ready to arm after 90 s (sim)" in master.text, master.text
    assert 'drone 2 said "PreArm: Battery 1 below minimum arming voltage' in master.text
    assert "abort: before the take-off; both stay on the ground" in master.text
    assert sim.stop() == 0
    log = rows(workdir / "truth.csv")
    assert {r["v1_armed"] for r in log} == {"0"} and {r["v2_armed"] for r in log} == {"0"}


def test_a_take_off_refused_by_drone_1_brings_the_climbing_drone_2_back_down(stack) -> None:
    """Drone 1 disarms itself at once (DISARM_DELAY), so it refuses the take-off that drone
    2, first, has begun (armed; how far it climbs before the master's abort reaches it is the
    machine's timing): both land at once, and the object is never dropped."""
    workdir, key, sim = stack
    # Under one poll of the SITL: drone 1 disarms before anything sent after its arming's
    # acknowledgement can reach it, however soon the master sends it.
    _set_param(1, "DISARM_DELAY", POLL_EVERY_S / 2)
    master = master_fly(workdir, key, "--goal", GOAL)
    _aborted(master, 'MAV_CMD_NAV_TAKEOFF refused (drone 1: MAV_RESULT_FAILED "Takeoff needs the')
    rows = _truth_once_both_disarmed(workdir, sim)
    assert any(r["v2_armed"] == "1" for r in rows)  # drone 2 had begun the take-off


def test_a_mode_refused_at_the_take_off_lands_both_on_the_ground(stack) -> None:
    """Drone 2 refuses GUIDED from a companion (FLTMODE_GCSBLOCK's Guided bit, as a pilot
    sets it): the mission aborts before arming, and nothing lifts."""
    workdir, key, sim = stack
    _set_param(2, "FLTMODE_GCSBLOCK", 16)
    master = master_fly(workdir, key, "--goal", GOAL)
    _aborted(master, 'MAV_CMD_DO_SET_MODE refused (drone 2: MAV_RESULT_FAILED "Mode change')
    rows = _truth_once_both_disarmed(workdir, sim)
    assert max(-float(r["v2_d_m"]) for r in rows) < 0.5


def test_an_estimate_lost_in_flight_brakes_then_lands_both(stack) -> None:
    """A ground station switches drone 2's IMU stream off while the pair carries the object:
    the master's estimate of drone 2 has no IMU for 0.5 s, and the pair brakes and lands
    together, the object set down."""
    workdir, key, sim = stack
    master = master_fly(workdir, key, "--goal", "30,0")
    master.wait_for("t = ", 120.0)  # the first decision: both airborne, carrying
    gcs = SimLink(2, pace=False)
    gcs.drain()
    gcs.conn.mav.command_long_send(
        2, 1, ML.MAV_CMD_SET_MESSAGE_INTERVAL, 0, ML.MAVLINK_MSG_ID_SCALED_IMU, -1, 0, 0, 0, 0, 0
    )
    gcs.close()
    _aborted(master, "the estimate of drone 2 is lost: no SCALED_IMU since")
    _truth_once_both_disarmed(workdir, sim)


def _radio(*faults: str) -> Child:
    """``flightsim radio`` between the companions, with ``faults``: the test stops it."""
    args = ["radio", "--listen", str(PORTS.channel), "--to", str(PORTS.radio)]
    child = Child.start("flightsim radio", "flightsim.cli", [*args, *faults])
    child.wait_for("radio: relaying", READY_S)
    return child


def test_the_radio_lost_in_the_take_off_holds_drone_1_until_drone_2_lands(stack) -> None:
    """The radio channel stops as drone 2 climbs (by its own altitude): the master aborts,
    drone 1 climbs on, holds until drone 2's relay lands it, and lands with it."""
    workdir, key, sim = stack
    channel = _radio()
    try:
        master = master_fly(
            workdir, key, "--goal", GOAL, "--slave", f"udpout:127.0.0.1:{PORTS.channel}"
        )
        master.wait_for("GUIDED, arm and take off", 120.0)
        SimLink(2, pace=False).wait_altitude(1.0, 10.0, 30.0)
        os.kill(channel.proc.pid, signal.SIGSTOP)  # nothing more passes, either way
        _aborted_radio(master, "radio link to drone 2 lost during the take-off")
        _truth_once_both_disarmed(workdir, sim)
    finally:
        os.kill(channel.proc.pid, signal.SIGCONT)
        channel.stop()


def _aborted_radio(master: Child, why: str) -> None:
    assert master.wait(240) == 3, master.text
    assert f"abort: {why}" in master.text, master.text
    assert "holding until" in master.text and "when its relay lands it" in master.text
    assert "drone 2 unheard (its relay lands it)" in master.text, master.text


def test_a_link_too_slow_for_the_waits_is_refused_before_the_take_off(stack) -> None:
    """A radio link with 2 s of latency each way: the master hears drone 2 4 s late, which its
    2 s waits cannot hold. It measures that by TIMESYNC while it gets ready, says so in one
    sentence, and takes nothing off the ground."""
    workdir, key, sim = stack
    channel = _radio("--latency-ms", "2000")
    try:
        slave_link = f"udpout:127.0.0.1:{PORTS.channel}"
        master = master_fly(workdir, key, "--goal", GOAL, "--slave", slave_link)
        assert master.wait(240) == 3, master.text
        assert "this master hears drone 2 up to" in master.text, master.text
        assert "its 2 s waits cannot hold; not taking off" in master.text
        assert "abort: before the take-off; both stay on the ground" in master.text
        assert "Traceback" not in master.text
    finally:
        channel.stop()
    assert sim.stop() == 0
    log = rows(workdir / "truth.csv")
    assert {r["v1_armed"] for r in log} == {"0"} and {r["v2_armed"] for r in log} == {"0"}
