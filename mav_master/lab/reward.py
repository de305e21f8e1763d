"""The reward of Table I and Eq. 2 (§II.B.3)."""

from __future__ import annotations

import bisect
import math

from mav_master.lab.learner_config import RewardConfig


def distance_reward(d_m: float, config: RewardConfig, goal_radius_m: float) -> float:
    """The reward for being ``d_m`` from the goal, in ``table`` or ``formula`` mode; within
    ``goal_radius_m`` (the mission's, master.toml) it is the goal's."""
    if d_m < goal_radius_m:
        return config.goal_reward
    band = bisect.bisect_right(config.band_d_max_m, d_m)
    if band >= len(config.band_d_max_m):
        return config.beyond_per_m * d_m
    if config.mode == "table":
        return config.band_total[band]
    return config.band_base[band] * (1.0 - math.exp(-config.band_growth[band] / d_m))


def shaping(d_history_m: list[float], config: RewardConfig) -> float:
    """Closer in two consecutive actions earns ``closer_twice``; farther, ``farther_twice``."""
    if len(d_history_m) < 3:
        return 0.0
    a, b, c = d_history_m[-3:]
    if a > b > c:
        return config.closer_twice
    if a < b < c:
        return config.farther_twice
    return 0.0
