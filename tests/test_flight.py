"""Behaviour of the built-in autopilot flying the pair with the object, on simulated time."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import pytest
from conftest import HOVER_ALT_M
from waits import height_m, wait_disarmed, wait_event, wait_groundspeed

from flightsim.autopilot.ekf3_gps import EKF_SETTLE_S
from flightsim.cli import main as flightsim_main
from flightsim.world import scripted_flights
from flightsim.world.world import World
from mav_common.geo import wrap_pi
from mav_common.protocol import Mode

STEP_MPS = 2.0


def _send_velocity(
    world: World, vel_ned_mps: tuple[float, float, float], yaw_rate_rps: float = 0.0
) -> None:
    for v in world.vehicles:
        assert v.autopilot.set_velocity_target(vel_ned_mps, yaw_rate_rps) is None


def test_hover_with_object_holds_altitude(airborne_pair: World) -> None:
    """Hovering with the object, both drones stay within 0.3 m of the take-off altitude."""
    world = airborne_pair
    worst = 0.0
    for _ in range(200):
        world.run(0.05)
        for i in range(2):
            worst = max(worst, abs(height_m(world, i) - HOVER_ALT_M))
    assert worst <= 0.3, f"altitude error reached {worst:.3f} m"
    assert world.payload.attached and world.payload.lifted
    # The object hangs below the pair, between them.
    assert -world.payload.pos_ned_m[2] < HOVER_ALT_M - 1.0
    # MOT_THST_HOVER is the measured hover throttle with the object.
    for v in world.vehicles:
        assert abs(v.autopilot.throttle - v.params.MOT_THST_HOVER) < 0.03


def test_velocity_step_settles_within_2s_with_little_overshoot(airborne_pair: World) -> None:
    """A 0 -> 2 m/s step settles into a 5 % band within 2 s, overshooting by under 20 %."""
    world = airborne_pair
    start = world.time_s
    samples: list[tuple[float, float]] = []
    while world.time_s < start + 8.0:
        _send_velocity(world, (STEP_MPS, 0.0, 0.0))
        for _ in range(10):
            world.run(0.05)
            samples.append((world.time_s - start, world.states[0].vel_ned_mps[0]))
    peak = max(v for _, v in samples)
    overshoot = (peak - STEP_MPS) / STEP_MPS
    outside = [t for t, v in samples if abs(v - STEP_MPS) > 0.05 * STEP_MPS]
    settle_s = max(outside) if outside else 0.0
    assert overshoot < 0.20, f"overshoot {overshoot:.1%}"
    assert settle_s <= 2.0, f"settled after {settle_s:.2f} s"
    assert world.payload.attached


def test_yaw_rate_target_turns_the_pair(airborne_pair: World) -> None:
    """A velocity+yaw-rate target of 20 deg/s turns each drone by 20 deg per second."""
    world = airborne_pair
    yaw0 = [s.yaw_rad for s in world.states]
    rate = math.radians(20.0)
    for _ in range(8):
        _send_velocity(world, (0.0, 0.0, 0.0), rate)
        world.run(0.5)
    _send_velocity(world, (0.0, 0.0, 0.0), 0.0)
    world.run(2.0)
    for i, s in enumerate(world.states):
        turned = math.degrees(wrap_pi(s.yaw_rad - yaw0[i]))
        assert 70.0 <= turned <= 90.0, f"vehicle {i + 1} turned {turned:.1f} deg"
    assert world.payload.attached


def test_position_target_with_yaw(airborne_pair: World) -> None:
    """A position target with a heading brings the drone there and turns it to the heading."""
    world = airborne_pair
    ap = world.vehicles[0].autopilot
    target = (4.0, 1.0, -6.0)
    assert ap.set_position_target(target, math.radians(45.0)) is None
    world.run(15.0)
    s = world.states[0]
    assert math.dist(s.pos_ned_m, target) < 0.3
    assert abs(math.degrees(wrap_pi(s.yaw_rad - math.radians(45.0)))) < 3.0


def test_take_off_lifts_the_object_and_land_disarms(pair: World) -> None:
    """GUIDED take-off lifts the object off the ground; LAND brings both down and disarms."""
    world = pair
    assert not world.payload.lifted
    scripted_flights.take_off(world, HOVER_ALT_M)
    wait_event(world, "payload_lifted", 10.0)
    for v in world.vehicles:
        assert v.autopilot.set_mode(Mode.LAND) is None
    for i in range(2):
        wait_disarmed(world, i, 60.0)
        assert height_m(world, i) < 0.3
    kinds = [e.kind for e in world.events]
    assert kinds.count("drone_ground") == 2
    # Brought down at the landing speed, the object is set down, not dropped.
    assert world.payload.state == "set down"
    assert "payload_set_down" in kinds and "payload_dropped" not in kinds


def test_guid_timeout_stops_the_vehicle(airborne_pair: World) -> None:
    """When velocity targets stop arriving, the drones stop after GUID_TIMEOUT (sim time)."""
    world = airborne_pair
    for _ in range(8):
        _send_velocity(world, (STEP_MPS, 0.0, 0.0))
        world.run(0.5)
    wait_groundspeed(world, 0, 1.8, 2.2, 1.0)
    timeout_s = world.vehicles[0].params.GUID_TIMEOUT
    world.run(timeout_s - 0.5)
    assert math.hypot(*world.states[0].vel_ned_mps[:2]) > 1.5, "stopped before GUID_TIMEOUT"
    wait_groundspeed(world, 0, 0.0, 0.2, 6.0)
    stopped_at = world.states[0].pos_ned_m
    world.run(5.0)
    assert math.dist(world.states[0].pos_ned_m, stopped_at) < 0.5
    assert world.payload.attached


def test_brake_and_loiter_hold_position(airborne_pair: World) -> None:
    """BRAKE stops a moving pair and holds; LOITER holds where it is switched in."""
    world = airborne_pair
    for _ in range(6):
        _send_velocity(world, (0.0, STEP_MPS, 0.0))
        world.run(0.5)
    for v in world.vehicles:
        assert v.autopilot.set_mode(Mode.BRAKE) is None
    wait_groundspeed(world, 0, 0.0, 0.15, 8.0)
    for v in world.vehicles:
        assert v.autopilot.set_mode(Mode.LOITER) is None
    held = world.states[1].pos_ned_m
    world.run(10.0)
    assert math.dist(world.states[1].pos_ned_m, held) < 0.5
    # Targets are refused outside GUIDED.
    reason = world.vehicles[0].autopilot.set_velocity_target((1.0, 0.0, 0.0))
    assert reason is not None and "GUIDED" in reason


def test_object_drops_when_a_tether_is_overloaded(world_config, copter_params) -> None:
    """A tension limit below the hover tension drops the object during the lift."""
    config = dataclasses.replace(
        world_config, payload=dataclasses.replace(world_config.payload, tension_limit_n=1.5)
    )
    world = World(config, copter_params)
    scripted_flights.take_off(world, HOVER_ALT_M)
    world.run(3.0)
    drops = [e for e in world.events if e.kind == "payload_dropped"]
    assert [e.detail for e in drops] == ["tension"]
    assert not world.payload.attached
    assert world.payload.on_ground


def _lower_until_the_object_touches(world: World, descent_mps: float) -> None:
    for _ in range(120):
        _send_velocity(world, (0.0, 0.0, descent_mps))
        world.run(0.25)
        if world.payload.on_ground:
            return
    raise AssertionError("the object never reached the ground")


def test_an_object_lowered_fast_onto_the_ground_in_flight_is_dropped(airborne_pair: World) -> None:
    """Descending at 1.5 m/s until the hanging object hits the ground drops it."""
    world = airborne_pair
    _lower_until_the_object_touches(world, 1.5)
    drops = [e for e in world.events if e.kind == "payload_dropped"]
    assert [e.detail for e in drops] == ["ground contact"]
    assert world.payload.state == "dropped"
    assert all(height_m(world, i) > 1.0 for i in range(2)), "the drones came down too"


def test_an_object_lowered_gently_is_set_down_and_lifted_again(airborne_pair: World) -> None:
    """At 0.5 m/s the object is set down, still on its tethers; climbing lifts it again."""
    world = airborne_pair
    _lower_until_the_object_touches(world, 0.5)
    world.run(0.5)
    assert world.payload.state == "set down"
    assert [e.kind for e in world.events if e.kind.startswith("payload")] == [
        "payload_lifted",
        "payload_set_down",
    ]
    for _ in range(12):
        _send_velocity(world, (0.0, 0.0, -0.5))
        world.run(0.25)
    assert world.payload.state == "attached" and -world.payload.pos_ned_m[2] > 0.3
    assert world.events[-1].kind == "payload_lifted"


def test_drones_flying_together_report_a_collision(airborne_pair: World) -> None:
    """The touch sensor reports the drones closing inside the collision radius."""
    world = airborne_pair
    v1, v2 = world.vehicles
    for _ in range(10):
        assert v1.autopilot.set_velocity_target((0.0, 0.5, 0.0)) is None
        assert v2.autopilot.set_velocity_target((0.0, -0.5, 0.0)) is None
        world.run(0.5)
        if any(e.kind == "drone_collision" for e in world.events):
            break
    collisions = [e for e in world.events if e.kind == "drone_collision"]
    assert len(collisions) == 1
    gap = math.dist(world.world_position_ned_m(0), world.world_position_ned_m(1))
    assert gap < world.config.contacts.collision_radius_m + 0.2


def test_arming_checks(pair: World) -> None:
    """Arming needs a 3D GPS fix, then EKF3's position estimate, and an armable mode, as
    ArduCopter's pre-arm checks; each refusal in ArduCopter's words."""
    world = pair
    ap = world.vehicles[0].autopilot
    assert ap.set_mode(Mode.GUIDED) is None
    assert ap.arm() == "Arm: GPS 1: Bad fix" and not ap.armed
    world.run(world.config.gps.fix_delay_s + 0.5)
    assert world.vehicles[0].gps_sample.fix_type >= 3
    assert ap.arm() == "Arm: Need Position Estimate" and not ap.armed
    said = [text for _, text in ap.messages]
    assert "PreArm: GPS 1: Bad fix" in said and "EKF3 IMU0 origin set" not in said
    world.run(EKF_SETTLE_S)
    assert "EKF3 IMU0 origin set" in [text for _, text in ap.messages]
    assert ap.set_mode(Mode.LAND) is None
    assert "not armable" in ap.arm()
    assert ap.set_mode(Mode.GUIDED) is None
    assert ap.takeoff(5.0) is not None, "take-off accepted while disarmed"
    assert ap.arm() is None and ap.armed


def test_idle_on_the_ground_disarms_after_disarm_delay(pair: World) -> None:
    """Armed on the ground without taking off, the drone disarms after DISARM_DELAY."""
    world = pair
    world.run(world.config.gps.fix_delay_s + EKF_SETTLE_S + 0.5)
    ap = world.vehicles[1].autopilot
    assert ap.set_mode(Mode.GUIDED) is None and ap.arm() is None
    world.run(ap.params.DISARM_DELAY - 1.0)
    assert ap.armed
    wait_disarmed(world, 1, 2.0)


@pytest.mark.parametrize("seed", [3])
def test_same_seed_same_flight(tmp_path, world_config, copter_params, seed: int) -> None:
    """Two lockstep runs with one seed write identical truth logs; another seed differs."""

    def fly(seed: int, name: str) -> tuple[bytes, list[float]]:
        log = tmp_path / name
        world = World(world_config, copter_params, seed=seed, truth_log=log)
        scripted_flights.take_off(world, 3.0)
        scripted_flights.fly_legs(world, scripted_flights.BOX[:2])
        gps = [world.vehicles[0].gps_sample.lat_deg, world.vehicles[1].imu_sample.accel_frd_mps2[0]]
        world.close()
        return log.read_bytes(), gps

    first, gps_a = fly(seed, "a.csv")
    second, gps_b = fly(seed, "b.csv")
    _, gps_c = fly(seed + 1, "c.csv")
    assert first == second
    assert gps_a == gps_b
    assert gps_a != gps_c


def test_the_truth_log_ends_with_the_state_the_world_stopped_in(
    tmp_path, world_config, copter_params
) -> None:
    """A world stopped between two of the log's rows still writes where it stopped, so a
    landing seen on the link just before the stop is in the log too."""
    log = tmp_path / "truth.csv"
    world = World(world_config, copter_params, seed=1, truth_log=log)
    world.run(0.013)  # between two rows at 50 Hz
    stopped_s = world.time_s
    world.close()
    with open(log, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["t_s"]) == pytest.approx(stopped_s, abs=1e-4)
    assert float(rows[-2]["t_s"]) == pytest.approx(0.0, abs=1e-4)


DEMO_REFERENCE = Path(__file__).parent / "data" / "demo-seed3-truth.csv"
POSITION_TOLERANCE_M = 0.001


def test_demo_flies_the_reference_flight(tmp_path) -> None:
    """``flightsim demo --seed 3`` flies the committed reference flight: every tenth row of
    its truth log (5 Hz) within 1 mm in every position, and the object's state the same.

    The simulator's speed-up left this flight byte-identical; a change that alters the
    flight, such as a step reordered or a sensor drawn at another time, fails here.
    """
    assert flightsim_main(["demo", "--seed", "3", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "truth.csv", newline="") as fh:
        flown = list(csv.DictReader(fh))[::10]
    with open(DEMO_REFERENCE, newline="") as fh:
        reference = list(csv.DictReader(fh))
    assert len(flown) == len(reference)
    worst_m = 0.0
    for row, ref in zip(flown, reference, strict=True):
        assert row["t_s"] == ref["t_s"] and row["payload_state"] == ref["payload_state"]
        diffs = [abs(float(row[k]) - float(v)) for k, v in ref.items() if k.endswith("_m")]
        worst_m = max(worst_m, *diffs)
    assert worst_m <= POSITION_TOLERANCE_M, f"{worst_m:.4f} m from the reference flight"


LANDED_DRIFT_LIMIT_M = 0.1


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("with_object", [True, False], ids=["object-set-down", "object-dropped"])
def test_a_landed_drone_stays_where_it_touched_down(
    world_config, copter_params, seed: int, with_object: bool
) -> None:
    """Both drones, told to land while flying a turning leg at 2 m/s, stay within 0.1 m of
    where they touched down for 60 s disarmed: with the object set down beside them (its
    tethers released at the touch: no pull of theirs may stay on the drones), and with the
    object dropped at the lift (a tension limit below the hover tension)."""
    config = world_config
    if not with_object:
        config = dataclasses.replace(
            world_config, payload=dataclasses.replace(world_config.payload, tension_limit_n=1.5)
        )
    world = World(config, copter_params, seed=seed, heading_deg=30.0 * seed)
    scripted_flights.take_off(world, HOVER_ALT_M)
    scripted_flights.fly_legs(world, scripted_flights.BOX[:4])
    for v in world.vehicles:
        assert v.autopilot.set_mode(Mode.LAND) is None
    touched: dict[int, tuple[float, float, float]] = {}
    while any(v.autopilot.armed for v in world.vehicles):
        world.run(0.02)
        for i, v in enumerate(world.vehicles):
            if v.autopilot.landed and i not in touched:
                touched[i] = world.world_position_ned_m(i)
        assert world.time_s < 200.0, "the pair did not land"
    assert world.payload.state == ("set down" if with_object else "dropped")
    assert world.payload.on_ground
    world.run(60.0)
    for i, start in touched.items():
        drift_m = math.dist(start[:2], world.world_position_ned_m(i)[:2])
        assert drift_m < LANDED_DRIFT_LIMIT_M, f"drone {i + 1} slid {drift_m:.2f} m"


def _windy(world_config, north_mps: float, east_mps: float, w20_mps: float = 0.0):
    wind = dataclasses.replace(
        world_config.wind, velocity_ne_mps=(north_mps, east_mps), turbulence_w20_mps=w20_mps
    )
    return dataclasses.replace(world_config, wind=wind)


def test_a_steady_wind_leans_the_hovering_pair_into_it_and_pushes_the_object_downwind(
    world_config, copter_params
) -> None:
    """5 m/s from the south (JSBSim's atmosphere): both drones pitch into it, still hold
    their place within 0.5 m, and the object's drag carries it downwind of the pair."""

    def hover(config) -> tuple[float, float, float]:
        world = World(config, copter_params, seed=2)
        scripted_flights.take_off(world, HOVER_ALT_M)
        world.run(15.0)
        start = [world.world_position_ned_m(i) for i in range(2)]
        world.run(10.0)
        drift = max(math.dist(start[i][:2], world.world_position_ned_m(i)[:2]) for i in range(2))
        mid_n = (world.world_position_ned_m(0)[0] + world.world_position_ned_m(1)[0]) / 2.0
        return world.states[0].pitch_rad, world.payload.pos_ned_m[0] - mid_n, drift

    calm_pitch, calm_offset_m, _ = hover(world_config)
    pitch, offset_m, drift_m = hover(_windy(world_config, 5.0, 0.0))
    assert pitch > calm_pitch + math.radians(1.0)  # nose up: leaning back, south, into it
    assert offset_m > calm_offset_m + 0.05
    assert drift_m < 0.5


def test_turbulence_is_seeded_like_everything_else(world_config, copter_params) -> None:
    """Light turbulence (W20 7.7 m/s) shakes the pair; one seed, one flight."""

    def fly(seed: int) -> list[float]:
        world = World(_windy(world_config, 0.0, 5.0, w20_mps=7.7), copter_params, seed=seed)
        scripted_flights.take_off(world, HOVER_ALT_M)
        track = []
        for _ in range(100):
            world.run(0.1)
            track.append(world.vehicles[0].airframe.air_velocity_ned_mps()[1])
        return track

    first, again, other = fly(4), fly(4), fly(5)
    assert first == again and first != other
    assert max(first) - min(first) > 0.2  # gusts, not a steady 5 m/s
