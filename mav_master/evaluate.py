"""``mav-master eval``: a policy over seeded episodes of the default scenario."""

from __future__ import annotations

import math
import statistics

from tqdm import tqdm

from mav_master.env import MasterSlaveCarryEnv
from mav_master.learner_config import LearnerConfig
from mav_master.policies import Policy

EVAL_SEED_STRIDE = 7919  # evaluation episodes are seeded apart from training ones


def evaluate(
    policy: Policy,
    episodes: int,
    seed: int,
    config: LearnerConfig,
    progress: bool = False,
    goal_ned_m: tuple[float, float, float] | None = None,
) -> dict[str, object]:
    """Success rate, time to goal, path efficiency, peak object swing, drops, collisions, over
    the scenario's seeded goals, or over one fixed ``goal_ned_m``."""
    options = {"goal_ned_m": goal_ned_m} if goal_ned_m is not None else None
    env = MasterSlaveCarryEnv(config, action_mode=policy.action_mode)
    outcomes, times, efficiencies, swings, misses = [], [], [], [], []
    drops = collisions = 0
    for episode in tqdm(range(episodes), disable=not progress, unit="ep"):
        obs, info = env.reset(seed=seed * EVAL_SEED_STRIDE + episode, options=options)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, env.situation()))
            done = terminated or truncated
        outcomes.append(info["outcome"])
        kinds = [kind for _, kind, _ in info["events"]]
        drops += "payload_dropped" in kinds
        collisions += any(k in kinds for k in ("drone_collision", "payload_touch", "drone_ground"))
        swings.append(info["peak_swing_m"])
        if info["outcome"] == "goal":
            times.append(info["time_s"])
            efficiencies.append(min(info["straight_m"] / max(info["path_m"], 1e-9), 1.0))
            misses.append(info["truth_distance_m"])
    successes = outcomes.count("goal")
    return {
        "policy": policy.name,
        "episodes": episodes,
        "seed": seed,
        "success_rate": successes / episodes,
        "mean_time_to_goal_s": statistics.fmean(times) if times else math.nan,
        "path_efficiency": statistics.fmean(efficiencies) if efficiencies else math.nan,
        "mean_truth_miss_m": statistics.fmean(misses) if misses else math.nan,
        "peak_swing_m": max(swings),
        "mean_peak_swing_m": statistics.fmean(swings),
        "drops": drops,
        "collisions": collisions,
        "outcomes": {o: outcomes.count(o) for o in sorted(set(map(str, outcomes)))},
    }
