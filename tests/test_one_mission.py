"""Training and flight are one mission: the env and the live three-process stack, flown by the
scripted oracle on the same goal, heading and noise seed, take the same decisions."""

from __future__ import annotations

import json
import math

import pytest
from processes import make_key, master_fly, sitl, slave

from flightsim.config.world_config import load_world
from flightsim.world.truth_log import read_truth
from mav_master.config import load_master
from mav_master.lab.env import MasterSlaveCarryEnv
from mav_master.mission.outcome import Outcome
from mav_master.policy.policies import ScriptedPolicy

GOAL_NE_M = (12.0, -6.0)
TURN_DECISIONS = 5  # the first decisions, turning toward the goal and setting off
TURN_DIFFERENCES = 1  # of them (measured: none in 6 runs, 4 of them with both cores busy)
MAX_EXTRA_DECISIONS = 5  # of about 24 (measured: 17 to 23 live against 24 in training)
PERIOD_WITHIN = 0.05  # the live decisions' mean period, relative to period_s
END_WITHIN_M = 1.0  # the pair's true midpoints when each mission declared the goal reached
# (measured: 0.10 to 0.28 m apart over six runs)


def _env_actions() -> tuple[list[str], str | None, tuple[float, float]]:
    world = load_world()
    alt_m = load_master().mission.takeoff_alt_m
    env = MasterSlaveCarryEnv()
    options = {
        "goal_ned_m": (*GOAL_NE_M, -alt_m),
        "heading_deg": world.formation.start_heading_deg,
        "world_seed": world.seed,
    }
    obs, _ = env.reset(seed=0, options=options)
    policy, actions = ScriptedPolicy(), []
    done, info = False, {}
    while not done:
        action = policy.act(obs, env.situation())
        actions.append(action.name.lower())
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return actions, info["outcome"], info["truth_midpoint_ne_m"]


@pytest.mark.slow
def test_the_env_and_a_live_flight_take_the_same_decisions(tmp_path) -> None:
    trained, outcome, env_end = _env_actions()
    assert outcome is Outcome.GOAL
    key = make_key(tmp_path)
    sim, relay = sitl(tmp_path, "--wait"), None  # time 0 once both companions are there
    try:
        relay = slave(tmp_path, key)
        master = master_fly(tmp_path, key, "--goal", ",".join(f"{g:g}" for g in GOAL_NE_M))
        assert master.wait(180) == 0, master.text
    finally:
        if relay is not None:
            relay.stop()
        sim.stop()
    flight = json.loads((tmp_path / "master.json").read_text())
    flown = [a["action"] for a in flight["actions"]]
    # The turn toward the goal is geometry: the same but for at most one near-tie, at its end or
    # the first correction after it. The SITL waits for the master to act on each TIMESYNC
    # request before it runs more than LAG_S on, so a decision and its setpoints land at most
    # that late on the drones' clock, however busy the machine; the mission itself starts at
    # another instant (once its companions have read the first telemetry) and samples the GPS
    # noise at other instants, so the corrections after it are alike, not identical, and
    # both end at one place.
    # A near-tie that turns the pair less or more can make those corrections fewer, so the
    # live flight is held to training's count from above, and each of its actions to
    # training's length on average.
    turn = zip(flown[:TURN_DECISIONS], trained[:TURN_DECISIONS], strict=True)
    assert sum(live != env for live, env in turn) <= TURN_DIFFERENCES, (trained, flown)
    assert len(flown) - len(trained) <= MAX_EXTRA_DECISIONS, (trained, flown)
    decided_s = [a["t_s"] for a in flight["actions"]]
    mean_period_s = (decided_s[-1] - decided_s[0]) / (len(decided_s) - 1)
    period_s = load_master().actions.period_s
    assert abs(mean_period_s / period_s - 1.0) <= PERIOD_WITHIN, decided_s
    rows = read_truth(tmp_path / "truth.csv")
    at_goal = min(range(len(rows["t_s"])), key=lambda i: abs(rows["t_s"][i] - flight["goal_s"]))
    live_end = [(rows[f"v1_{c}_m"][at_goal] + rows[f"v2_{c}_m"][at_goal]) / 2 for c in "ne"]
    assert math.dist(live_end, env_end) < END_WITHIN_M, (live_end, env_end)
