"""The pair's shape, kept: side by side, ``separation_m`` apart across the heading, each at
the carrying height.

The actions' setpoints (policy/actions.py) move the two drones open loop; each drone's velocity
tracking errs a little, and the tethers pull them together, so that over a flight the pair
would close up until one tether goes slack and the other carries the whole object. Each
setpoint is given a horizontal correction toward the shape, from both estimates, once the
error is beyond ``deadband_m`` (the estimates' noise, and what the policy learned to fly
with): half of the error beyond it each, times ``gain_per_s``, no faster than ``max_mps``.
Heights come from each autopilot's own (GLOBAL_POSITION_INT, its barometer and all): the
estimates' come from GPS altitude, a metre noisy, and would part them. A drone riding higher
than the other carries more of the object, and at close quarters all of it.
"""

from __future__ import annotations

import math

import numpy as np

from mav_master.config import FormationConfig
from mav_master.estimation.estimator import DroneEstimator


def corrections(
    left: DroneEstimator,
    right: DroneEstimator,
    heading_rad: float,
    separation_m: float,
    config: FormationConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """The NED velocity (m/s) to add to the left drone's setpoint, and to the right one's."""
    across = np.array([-math.sin(heading_rad), math.cos(heading_rad), 0.0])  # to the right
    apart = right.pos_ned_m - left.pos_ned_m
    error = separation_m * across - apart
    error[2] = 0.0
    size = float(np.linalg.norm(error))
    if size <= config.deadband_m:
        return np.zeros(3), np.zeros(3)
    speed = min(config.gain_per_s * (size - config.deadband_m) / 2.0, config.max_mps)
    half = error * speed / size
    return -half, half


def height_correction_mps(height_m: float, alt_m: float, config: FormationConfig) -> float:
    """The down velocity (m/s) that brings a drone at ``height_m`` back to ``alt_m``."""
    down = config.gain_per_s * (height_m - alt_m)
    return max(-config.max_mps, min(config.max_mps, down))
