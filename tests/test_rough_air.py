"""Rough air raises no false alarm: a glitch the pair's geometry does not vouch for is never
named, a false one held cannot feed itself, a real one is named and flown through, and a
fault the master finds ends its episode as the episode's outcome, never the run."""

from __future__ import annotations

import math

import pytest

from flightsim.config.world_config import load_world, with_overrides
from mav_master.lab.env import ABORTS, GpsGlitch, MasterSlaveCarryEnv
from mav_master.lab.evaluate import evaluation_seeds, false_alarms, run_episodes
from mav_master.lab.learner_config import load_learner
from mav_master.lab.rough_air import fly, glitch_plan, load_rough_air
from mav_master.mission.outcome import Outcome
from mav_master.policy.policies import ScriptedPolicy
from mav_master.policy.policy_choice import DEFAULT, load_policy

NO_ALARM = {"gps_glitches": 0, "drops": 0, "position_faults": 0, "pair_faults": 0}


def test_a_fault_the_master_finds_is_the_episodes_outcome_and_the_next_one_flies() -> None:
    env = MasterSlaveCarryEnv(start="airborne")
    options = {"goal_ned_m": (30.0, 0.0, -5.0), "heading_deg": 0.0}
    obs, _ = env.reset(seed=5, options=options)
    policy = ScriptedPolicy()
    env.world.set_param(1, "SIM_GPS1_ENABLE", 0.0)  # drone 2's GPS gone: its own fault
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, env.situation()))
        if terminated or truncated:
            break
    assert terminated and info["outcome"] is Outcome.PAIR_FAULT
    assert "lost its GPS fix" in info["fault"]
    assert reward == env.learner.reward.collision
    assert info["false_pair_fault"]  # the env made none it knows of

    obs, info = env.reset(seed=6, options=options)
    assert info["fault"] is None
    _, _, terminated, _, info = env.step(policy.act(obs, env.situation()))
    assert not terminated and info["outcome"] is None


def test_the_false_glitch_of_wind_from_135_degrees_no_longer_feeds_itself() -> None:
    """``eval --seed 950233 --wind=-5.657,5.657`` in moderate turbulence: its 7th episode
    named a false glitch in the take-off and ended 19.6 m apart on a position fault."""
    base = load_world()
    rough = base.wind.__class__(**{**base.wind.__dict__, "turbulence_w20_mps": 15.0})
    world = with_overrides(base.__class__(**{**base.__dict__, "wind": rough}), (-5.657, 5.657))
    learner = load_learner()
    policy = load_policy(DEFAULT, learner.scenario.frame)
    [episode] = run_episodes(policy, evaluation_seeds(950233, 7)[6:], learner, world=world)
    assert episode.seed == 7524895133
    assert episode.outcome is Outcome.GOAL, episode.fault
    assert episode.gps_glitches_named == ()
    assert false_alarms([episode]) == NO_ALARM


@pytest.mark.slow(minutes=1)
def test_drawn_rough_air_raises_no_false_alarm_and_a_real_glitch_is_named() -> None:
    """A property over params/rough_air.toml's worlds, on held-out seeds: four drawn worlds,
    two of them with a real glitch (benchmarks/rough_air.py holds a thousand)."""
    learner = load_learner()
    policy = load_policy(DEFAULT, learner.scenario.frame)
    config = load_rough_air()
    seeds = evaluation_seeds(4401, 4)
    glitches = glitch_plan(seeds, 2, config.glitch, 4401)
    episodes = fly(policy, seeds, learner, config, glitches)
    assert false_alarms(episodes) == NO_ALARM
    assert all(e.outcome not in (Outcome.FAILURE, *ABORTS) for e in episodes), episodes
    for episode in episodes:
        glitch = glitches.get(episode.seed)
        named = [sysid for sysid, _, _ in episode.gps_glitches_named]
        assert named == ([] if glitch is None else [glitch.sysid])
        if glitch is not None:  # named within a second or two of its making
            [(_, named_s, _)] = episode.gps_glitches_named
            assert 0.0 <= named_s - glitch.after_s < 2.0


def test_a_glitch_too_small_for_the_gate_is_named_by_its_step_and_flown_through() -> None:
    """The benchmark's seed 34843687: a 3.4 m glitch on drone 2, whose receiver is 1.7 times
    as noisy as assumed, in 7 m/s of wind and near-severe turbulence. Its fixes pass the gate,
    and the estimate took them in; now the step of its fixes against their velocities names
    it, as the other drone's fixes confirm."""
    learner = load_learner()
    policy = load_policy(DEFAULT, learner.scenario.frame)
    config = load_rough_air()
    seed = 34843687
    glitch = glitch_plan(evaluation_seeds(4400, 1000), 200, config.glitch, 4400)[seed]
    assert glitch.sysid == 2 and math.hypot(glitch.north_m, glitch.east_m) < 3.5
    [episode] = fly(policy, [seed], learner, config, {seed: glitch})
    [(sysid, named_s, off_m)] = episode.gps_glitches_named
    assert sysid == 2 and 0.0 < named_s - glitch.after_s < 3.0
    assert off_m == pytest.approx(math.hypot(glitch.north_m, glitch.east_m), abs=1.0)
    assert episode.outcome is Outcome.GOAL and episode.off_course_m < 2.0


def test_a_glitch_plan_draws_its_glitches_within_the_ranges_and_from_its_seed() -> None:
    config = load_rough_air().glitch
    seeds = list(range(100))
    plan = glitch_plan(seeds, 20, config, 7)
    assert len(plan) == 20 and plan == glitch_plan(seeds, 20, config, 7)
    assert {g.sysid for g in plan.values()} == {1, 2}
    for glitch in plan.values():
        assert isinstance(glitch, GpsGlitch)
        assert config.after_s[0] <= glitch.after_s <= config.after_s[1]
        size_m = math.hypot(glitch.north_m, glitch.east_m)
        assert config.size_m[0] - 1e-9 <= size_m <= config.size_m[1] + 1e-9
