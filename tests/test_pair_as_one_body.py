"""The master sees the pair as one body: a GPS glitch on one drone is found and flown through,
each drone's share of the object is estimated from what its autopilot reports, a drop is
seen and lands both, and flightsim's autopilot meets a glitch as EKF3 does."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from processes import INSTANCE
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from truth import NEAR_M, rows

from flightsim.autopilot.ekf3_gps import CLEARED_TEXT, GLITCH_TEXT, GPS_RETRY_TIME_S, GpsFusion
from flightsim.config.sim_params import M_PER_DEG_LAT
from mav_master.config import load_master
from mav_master.estimation.load_estimator import G_MPS2, LoadEstimator, ObjectWatch
from mav_master.lab.env import MasterSlaveCarryEnv
from mav_master.policy.policies import ScriptedPolicy

GLITCH_M = 15.0
DOWN_WITHIN_S = 60.0


def _noisy_fixes(rng: np.random.Generator, n: int, off_n_m: float = 0.0) -> list[tuple]:
    return [(off_n_m + rng.normal(0.0, 0.6), rng.normal(0.0, 0.6)) for _ in range(n)]


def test_ekf3_rejects_a_glitch_says_so_and_resets_to_it_after_its_retry_time() -> None:
    messages: list[tuple[int, str]] = []
    gps = GpsFusion(500.0, 0.5, messages)
    rng = np.random.default_rng(3)
    t_s = 0.0
    for fix in _noisy_fixes(rng, 100):  # 20 s of a 5 Hz GPS's noise: all fused
        assert gps.fuse(t_s, fix) is None
        t_s += 0.2
    assert messages == [] and not gps.glitching and math.hypot(*gps.offset_ne_m) < 0.5
    began_s, resets = t_s, []
    for fix in _noisy_fixes(rng, 50, GLITCH_M):
        step = gps.fuse(t_s, fix)
        if step is not None:
            resets.append((t_s, step))
        elif t_s - began_s < GPS_RETRY_TIME_S:
            assert gps.glitching and math.hypot(*gps.offset_ne_m) < 0.5  # rejected, held
        t_s += 0.2
    assert len(resets) == 1
    reset_s, step = resets[0]
    assert GPS_RETRY_TIME_S - 1e-6 <= reset_s - began_s < GPS_RETRY_TIME_S + 0.3
    assert abs(step[0] - GLITCH_M) < 2.0 and abs(gps.offset_ne_m[0] - GLITCH_M) < 2.0
    critical = mavlink.MAV_SEVERITY_CRITICAL
    assert messages == [(critical, GLITCH_TEXT), (critical, CLEARED_TEXT)]


def test_a_hovering_autopilot_holds_its_place_through_a_glitch_and_the_reset(airborne_pair):
    world = airborne_pair
    vehicle = world.vehicles[0]
    start = world.world_position_ned_m(0)
    world.set_param(0, "SIM_GPS1_GLTCH_X", GLITCH_M / M_PER_DEG_LAT)
    world.run(3.0)
    assert vehicle.autopilot.ekf_gps.glitching
    world.run(GPS_RETRY_TIME_S)
    # Its estimate is now the glitched GPS's, and its targets moved with it: it stays put.
    truth = vehicle.airframe.state().pos_ned_m
    assert abs(vehicle.autopilot.nav.pos_ned_m[0] - truth[0] - GLITCH_M) < 2.0
    assert math.dist(world.world_position_ned_m(0)[:2], start[:2]) < 1.0


def test_a_cut_tether_drops_the_object_onto_the_other(airborne_pair):
    world = airborne_pair
    world.set_param(1, "SIM_TETHER_CUT", 1.0)
    world.run(2.0)
    assert world.payload.state == "dropped"
    assert any(e.kind == "payload_dropped" and e.detail == "tether 2 cut" for e in world.events)
    assert world.payload.tension_n[1] == 0.0 and world.payload.tension_n[0] > 1.0


def _hover_messages(estimator: LoadEstimator, load_n: float, t_s: float) -> None:
    """What a level, still drone carrying ``load_n`` reports: its motors at the thrust that
    holds its weight and the load, its IMU at 1 g."""
    cfg = estimator.config
    per_motor_n = (cfg.drone_mass_kg * G_MPS2 + load_n) / 4.0
    a, b = cfg.thrust_quad_n, cfg.thrust_lin_n
    u = (-b + math.sqrt(b * b + 4.0 * a * per_motor_n)) / (2.0 * a)
    pwm = round(cfg.pwm_min + u * (cfg.pwm_max - cfg.pwm_min))
    ms = round(t_s * 1000)
    estimator.feed(mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    estimator.feed(mavlink.MAVLink_scaled_imu_message(ms, 0, 0, -1000, 0, 0, 0, 0, 0, 0))
    servo = mavlink.MAVLink_servo_output_raw_message(ms * 1000, 0, *[pwm] * 4, 0, 0, 0, 0)
    estimator.feed(servo)


def test_the_shares_tell_lifted_then_dropped_in_flight_and_set_down_landing() -> None:
    cfg = load_master().load
    loads = {1: LoadEstimator(cfg), 2: LoadEstimator(cfg)}
    watch = ObjectWatch(cfg, loads)
    seen: list[tuple[float, str]] = []

    def fly(
        shares: tuple[float, float],
        seconds: float,
        t_s: float,
        landing: bool,
        heights_m: tuple[float, float] = (5.0, 5.0),
    ) -> float:
        for _ in range(round(seconds * 10)):  # SERVO_OUTPUT_RAW at 10 Hz
            for sysid, share in zip(loads, shares, strict=True):
                _hover_messages(loads[sysid], share, t_s)
            changed = watch.update(t_s, landing, dict(zip(loads, heights_m, strict=True)))
            if changed:
                seen.append((t_s, changed))
            t_s += 0.1
        return t_s

    t_s = fly((0.0, 0.0), 3.0, 0.0, False)
    assert seen == [] and watch.state == "attached"
    t_s = fly((2.0, 2.0), 5.0, t_s, False)
    assert [s for _, s in seen] == ["lifted"] and abs(loads[1].load_n - 2.0) < 0.1
    # Drone 1 riding 0.5 m lower, as in a climb with drone 2 ahead: it carries little, and
    # that is the tethers' geometry, not a drop.
    t_s = fly((0.3, 3.7), 3.0, t_s, False, heights_m=(4.5, 5.0))
    assert [s for _, s in seen] == ["lifted"]
    t_s = fly((2.0, 2.0), 2.0, t_s, False)
    cut_s = t_s
    t_s = fly((0.0, 4.0), 5.0, t_s, False)  # drone 1's tether cut: drone 2 takes it all
    assert [s for _, s in seen] == ["lifted", "dropped"]
    assert cfg.dropped_confirm_s <= seen[-1][0] - cut_s <= cfg.dropped_confirm_s + 1.0

    landing = ObjectWatch(cfg, {1: LoadEstimator(cfg), 2: LoadEstimator(cfg)})
    loads, watch, seen = landing.estimators, landing, []
    t_s = fly((2.0, 2.0), 5.0, 0.0, False)
    t_s = fly((0.0, 0.0), 3.0, t_s, True)  # on the ground at the goal, the drones above it
    assert [s for _, s in seen] == ["lifted", "set down"]


def test_a_momentary_dip_in_the_motor_outputs_leaves_the_share_where_it_was() -> None:
    """Over the radio each stream comes at 10 Hz, sampled apart: a motor output's momentary
    dip, paired with an IMU sample from before it, reads as a pull of about -4 N. One such
    sample in a steady 2 N share moves the estimate by under 0.1 N."""
    cfg = load_master().load
    estimator = LoadEstimator(cfg)
    t_s = 0.0
    for _ in range(50):
        _hover_messages(estimator, 2.0, t_s)
        t_s += 0.1
    # The dip: the outputs of a drone 6 N lighter, its IMU still at 1 g.
    for share in (-4.0, 2.0, 2.0):
        _hover_messages(estimator, share, t_s)
        t_s += 0.1
        assert abs(estimator.load_n - 2.0) < 0.1


def test_a_glitch_on_one_drone_is_named_and_its_estimate_stays_with_it() -> None:
    """In process: drone 2's GPS jumps 15 m in flight; the master names it within a second
    and its estimate of drone 2 stays within 1.5 m of the truth, flying on."""
    env = MasterSlaveCarryEnv(start="airborne")
    env.reset(seed=5, options={"goal_ned_m": (30.0, 0.0, -5.0), "heading_deg": 0.0})
    policy = ScriptedPolicy()
    glitch_at_s = env.world.time_s + 3.0
    made = False
    worst_m = 0.0
    for _ in range(20):
        if not made and env.world.time_s >= glitch_at_s:
            env.world.set_param(1, "SIM_GPS1_GLTCH_X", GLITCH_M / M_PER_DEG_LAT)
            made_s, made = env.link.time_s, True
        action = policy.act(env.mission.observation(), env.mission.situation())
        _, _, terminated, truncated, _ = env.step(action)
        truth = env.world.world_position_ned_m(1)
        estimate = env.link.pair.estimators[env.link.slave_sysid].pos_ned_m
        if made:
            worst_m = max(worst_m, math.dist(truth[:2], estimate[:2]))
        if terminated or truncated:
            break
    events = env.link.pair.geometry.events
    assert made and events and events[0].sysid == env.link.slave_sysid and events[0].glitch
    assert events[0].t_s - made_s < 1.0
    assert worst_m < 1.5


def _session(out, *extra: str) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "mav_master.cli", "session", "--speedup", "20"]
    args += ["--instance", str(INSTANCE), "--out", str(out), *extra]
    return subprocess.run(args, capture_output=True, text=True, timeout=400)


@pytest.mark.slow
def test_a_cut_tether_is_a_drop_both_land_and_the_session_says_so(tmp_path) -> None:
    out = tmp_path / "run"
    done = _session(out, "--goal", "30,0", "--fault", "22:tether-cut:1")
    assert done.returncode == 4, done.stdout + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    master = json.loads((out / "master.json").read_text())
    assert summary["outcome"] == "dropped" and not summary["success"]
    assert master["object"] == "dropped" and "the object dropped" in master["aborted"]
    cut_s = float(summary["faults_made"][0].split()[2])
    said_s = float(master["aborted"].split("t = ")[1].split()[0])
    # The shares below the drop line for load.dropped_confirm_s, a second or so after the cut.
    assert 0.0 < said_s - cut_s <= load_master().load.dropped_confirm_s + 1.0
    log = rows(out / "truth.csv")
    armed = [r for r in log if r["v1_armed"] == "1" or r["v2_armed"] == "1"]
    assert float(armed[-1]["t_s"]) - cut_s <= DOWN_WITHIN_S
    last = log[-1]
    assert last["v1_armed"] == last["v2_armed"] == "0"
    apart_m = math.dist(
        (float(last["v1_n_m"]), float(last["v1_e_m"])),
        (float(last["v2_n_m"]), float(last["v2_e_m"])),
    )
    assert apart_m < NEAR_M
