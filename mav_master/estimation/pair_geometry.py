"""The pair as one body: two drones on one object cannot part further than its tethers let
them, nor jump while their IMUs say they did not.

Each drone's estimator gates its own GPS fixes (the Mahalanobis test of estimator.py). A run
of ``glitch_fixes`` rejected fixes on one drone, ``glitch_min_m`` or more from its estimate on
average, while the other's fixes fit, is that drone's GPS glitch: the healthy drone vouches
for the master's clock, attitude and its own fixes, and the faulty drone's IMU says it did
not move as its GPS says. The master flies on: the glitch, the rejected fixes' mean distance
from the IMU's prediction, is held, and each fix less it is fused
(``DroneEstimator.hold_glitch``). Once a fix fits as it comes, the glitch is over.

Estimates further apart than ``max_separation_m`` (the tethers' reach, and the estimates'
error) are a position fault that names no drone (a drift no single fix betrays, or both GPS
at fault): the mission lands both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mav_master.config import GeometryConfig
from mav_master.estimation.estimator import DroneEstimator


@dataclass(frozen=True)
class GpsEvent:
    """Drone ``sysid``'s GPS glitched (``glitch`` True) or fits again, at ``t_s``; its fix
    was then ``off_m`` from the estimate."""

    sysid: int
    glitch: bool
    t_s: float
    off_m: float


class PairGeometry:
    def __init__(self, config: GeometryConfig, estimators: dict[int, DroneEstimator]) -> None:
        self.config = config
        self.estimators = estimators
        self.events: list[GpsEvent] = []

    def after_fix(self, sysid: int, t_s: float) -> None:
        """Drone ``sysid``'s estimator has just been given a GPS fix."""
        estimator = self.estimators[sysid]
        other = next(e for s, e in self.estimators.items() if s != sysid)
        glitching = self._glitching(sysid)
        if glitching and estimator.glitch_ned_m is None:
            self.events.append(GpsEvent(sysid, False, t_s, estimator.fix_off_m))
        elif (
            estimator.rejections_in_row >= self.config.glitch_fixes
            and estimator.rejected_off_m >= self.config.glitch_min_m
            and other.rejections_in_row == 0
            and other.glitch_ned_m is None
            and other.initialised
        ):
            estimator.hold_glitch()
            self.events.append(GpsEvent(sysid, True, t_s, estimator.fix_off_m))

    def _glitching(self, sysid: int) -> bool:
        """As the events so far say."""
        said = [e.glitch for e in self.events if e.sysid == sysid]
        return bool(said) and said[-1]

    def separation_m(self) -> float:
        a, b = (e.pos_ned_m for e in self.estimators.values())
        return float(np.linalg.norm(a - b))
