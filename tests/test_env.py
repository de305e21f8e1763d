"""MasterSlaveCarry-v0: Gymnasium's checker, determinism, and a solvable default scenario."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from flightsim.config.world_config import load_world
from mav_master.config import load_master
from mav_master.estimation.estimator import PairObservation
from mav_master.lab.env import ENV_ID, MasterSlaveCarryEnv
from mav_master.lab.evaluate import evaluate
from mav_master.lab.learner_config import load_learner
from mav_master.policy.actions import MIRRORED, Action
from mav_master.policy.policies import ScriptedPolicy
from mav_master.policy.policy_choice import SHIPPED_POLICY, load_policy


def test_the_env_passes_gymnasiums_checker() -> None:
    env = gymnasium.make(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (14,)
    assert env.action_space == gymnasium.spaces.Discrete(3)


def _rollout(seed: int, actions: list[int]) -> list[np.ndarray]:
    env = MasterSlaveCarryEnv(start="airborne")
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        seen.append(obs)
    return seen


def test_the_same_seed_gives_the_same_episode() -> None:
    actions = [0, 1, 0, 2, 0]
    first, second = _rollout(11, actions), _rollout(11, actions)
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    other = _rollout(12, actions)
    assert not np.array_equal(first[0], other[0])


def test_the_mirrored_flight_sees_the_mirrored_state() -> None:
    """Flying the mirror image (goal across the heading, every turn the other way) gives the
    mirror image of the state that training's mirrored transitions store: the drones swap
    sides, y and the roll and yaw changes change sign. Within the sensors' noise, which does
    not mirror (from the first decision on: the first state is the estimators' start from
    one GPS fix); without the mirroring the states would be many metres apart."""
    actions = [Action.FORWARD, Action.RIGHT, Action.RIGHT, Action.FORWARD, Action.LEFT]
    options = {"heading_deg": 0.0, "world_seed": 5}

    def fly(goal_e_m: float, turns: list[Action]) -> list[np.ndarray]:
        env = MasterSlaveCarryEnv(start="airborne")
        obs, _ = env.reset(seed=3, options={**options, "goal_ned_m": (16.0, goal_e_m, -5.0)})
        seen = [obs]
        for a in turns:
            obs, *_ = env.step(int(a))
            seen.append(obs)
        return seen

    flown = fly(9.0, actions)[1:]
    mirrored = fly(-9.0, [MIRRORED[a] for a in actions])[1:]
    positions = [1, 2, 3, 8, 9, 10]  # x, y, z of each drone
    worst = max(
        np.abs(PairObservation.mirror(a) - b)[positions].max()
        for a, b in zip(flown, mirrored, strict=True)
    )
    unmirrored = max(np.abs(a - b)[positions].max() for a, b in zip(flown, mirrored, strict=True))
    assert worst < 1.5 < 5.0 < unmirrored, (worst, unmirrored)
    yaw_changes = [
        (PairObservation.mirror(a)[6], b[6]) for a, b in zip(flown, mirrored, strict=True)
    ]
    assert all(abs(m - b) < 0.05 for m, b in yaw_changes)
    assert any(abs(b) > 0.1 for _, b in yaw_changes)  # the pair did turn


def test_the_episode_takes_off_from_the_ground_and_info_carries_the_truth() -> None:
    env = MasterSlaveCarryEnv()  # the default start: the ground, as in the paper
    obs, info = env.reset(seed=3)
    # Both drones at the carrying height, as their autopilots measure it: the take-off is done.
    alt_m = env.master.mission.takeoff_alt_m
    assert all(abs(h - alt_m) < 0.6 for h in env.link.heights_m.values())
    assert env.situation().distance_m > 4.0  # the goal is 5-35 m away
    assert info["payload_attached"] and -info["payload_ned_m"][2] > 1.0
    _, reward, terminated, truncated, info = env.step(0)
    assert not terminated and not truncated and reward > 0
    assert {"truth_midpoint_ne_m", "truth_distance_m", "events", "goal_ned_m"} <= set(info)


def test_independent_agents_drive_one_wheel_each() -> None:
    env = MasterSlaveCarryEnv(action_mode="wheels", start="airborne")
    env.reset(seed=5)
    assert env.action_space == gymnasium.spaces.MultiDiscrete([2, 2])
    before = env.situation().midpoint_ne_m
    for _ in range(3):
        env.step(np.array([1, 1]))  # both backward: a move the master cannot make
    after = env.situation().midpoint_ne_m
    assert np.hypot(after[0] - before[0], after[1] - before[1]) > 2.0


@pytest.mark.slow(minutes=1)
def test_the_scripted_oracle_solves_the_default_scenario() -> None:
    report = evaluate(ScriptedPolicy(), 12, seed=1, config=load_learner())
    assert report["success_rate"] == 1.0, report
    assert report["drops"] == 0 and report["collisions"] == 0


@pytest.mark.parametrize("bearing_deg", [180.0, -170.0])
def test_the_oracle_reaches_the_farthest_goal_behind_well_within_the_step_limit(
    bearing_deg: float,
) -> None:
    """The scenario's worst case, 35 m behind: a turn-around and the whole way, in time."""
    env = MasterSlaveCarryEnv()
    far = env.learner.scenario.goal_distance_max_m
    bearing = np.radians(30.0 + bearing_deg)
    goal = (far * np.cos(bearing), far * np.sin(bearing), -env.master.mission.takeoff_alt_m)
    obs, _ = env.reset(seed=8, options={"goal_ned_m": goal, "heading_deg": 30.0})
    oracle, steps, done = ScriptedPolicy(), 0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(oracle.act(obs, env.situation()))
        steps, done = steps + 1, terminated or truncated
    assert info["outcome"] == "goal"
    assert steps <= 0.8 * env.learner.scenario.max_steps, steps


def test_the_shipped_policy_loads_and_picks_actions() -> None:
    policy = load_policy("default", "goal-heading")
    assert policy.name == str(SHIPPED_POLICY) and policy.action_mode == "master"
    env = MasterSlaveCarryEnv(start="airborne")
    obs, _ = env.reset(seed=2)
    assert policy.act(obs, env.situation()) in (0, 1, 2)


@pytest.mark.parametrize("imu_rate_hz", [50.0, 100.0])
def test_training_hears_each_stream_at_the_rate_the_master_asks(imu_rate_hz: float) -> None:
    """The in-process link reads the links every 20 ms of simulated time, as flight does;
    a stream faster than that still comes at its own rate, each sample once; drone 2's comes
    at the radio's rate, as in flight."""
    master = load_master()
    master = dataclasses.replace(
        master, estimator=dataclasses.replace(master.estimator, imu_rate_hz=imu_rate_hz)
    )
    env = MasterSlaveCarryEnv(master=master, start="airborne")
    env.reset(seed=3)
    stamps_ms: dict[int, list[int]] = {1: [], 2: []}
    receive = env.link.transport.receive

    def counted(wait_s: float) -> list:
        received = receive(wait_s)
        for sysid, msg in received:
            if msg.get_type() == "SCALED_IMU":
                stamps_ms[sysid].append(msg.time_boot_ms)
        return received

    env.link.transport.receive = counted
    env.step(int(Action.FORWARD))
    # The own drone's at the asked rate, drone 2's at the radio's (mav_master/link/stream_rates.py).
    for sysid, rate_hz in ((1, imu_rate_hz), (2, master.estimator.radio_imu_rate_hz)):
        stamps = stamps_ms[sysid]
        assert set(np.diff(stamps)) == {round(1000 / rate_hz)}
        assert len(stamps) == pytest.approx(rate_hz * master.actions.period_s, abs=1)


def test_an_object_dropped_in_the_take_off_ends_the_episode_as_a_failure() -> None:
    """A tether that cannot hold the lift-off (its limit below the object's weight): the
    drop during reset's take-off is the first step's outcome, not a goal reached later."""
    world = load_world()
    weak = dataclasses.replace(
        world, payload=dataclasses.replace(world.payload, tension_limit_n=1.0)
    )
    env = MasterSlaveCarryEnv(world=weak)
    _, info = env.reset(seed=2)
    assert "payload_dropped" in [kind for _, kind, _ in info["events"]]
    _, reward, terminated, _, info = env.step(int(Action.FORWARD))
    assert terminated and info["outcome"] == "failure"
    assert reward == load_learner().reward.collision
