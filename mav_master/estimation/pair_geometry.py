"""The pair as one body: two drones on one object cannot part further than its tethers let
them, nor jump while their IMUs say they did not.

Each drone's estimator gates its own GPS fixes (the Mahalanobis test of estimator.py). A GPS
glitch on one drone is named on evidence that does not hang on that drone's estimate alone:

- its IMU and its own GPS velocity: a run of ``glitch_fixes`` rejected fixes, ``glitch_min_m``
  or more from the estimate on average (times the noisier receiver's measured noise over the
  noise assumed, estimator.py: none is named before both are measured), while the estimate,
  fed the fixes' velocity, coasts;
- the other drone: its fixes fit; the rejected fixes lie as far, on average,
  from where the other's fixes and the pair's shape (side by side, ``actions.separation_m``
  apart across the heading) put them; and the estimate lies within ``shape_tolerance_m`` of
  where the other's estimate and the shape put it. The tethers hold the drones in the shape.

A glitch too small for the gate, in a noisy receiver, is taken in by the estimate instead. It
is named on its own GPS velocity (fix_steps.py): the fixes of the last ``step_fixes`` stepped
from those of the ``step_fixes`` before by more than ``step_sigmas`` of their means' noise
(and ``glitch_min_m``), while the other drone's did not step, and the other's last
``witness_fixes`` fixes put this drone's out of the shape by that step, within
``shape_tolerance_m``. Their offset from the shape is held as the glitch: the step, taken
while it still grows, may fall short of it.

A glitch named either way is then measured by its step: the longest step over the next
``step_fixes`` fixes, found once the glitch's first fix starts the newer window, is its size
as the drone's own velocities tell it. The other drone cannot measure it as well once the
pair flies on the estimate: the formation holds the estimate in the shape, and a glitch held
at the wrong size then moves the drone itself out of it.

Rough air and a lift-off's snatch move the estimate itself off the fixes, on one drone or on
both alike; the other drone's fixes then put this drone's fixes in the shape, and no glitch is
named (the estimator gives the estimate up for the fixes, estimator.py).

The master flies on through a glitch: the rejected fixes' mean distance from the estimate is
held, and each fix less it is fused (``DroneEstimator.hold_glitch``). Held, it is tested
against the other drone on every fix, on the mean of the last ``witness_fixes``:

- the fixes as they come are back in the shape: there is no glitch (it is over, or there
  never was one), and the estimate starts again from the fix;
- the estimate has left the shape while the fixes are still out of it: the glitch held is the
  wrong size. It becomes the fixes' mean offset from the shape, as the other drone measures
  it, and the estimate starts again from the fix less it.

Estimates further apart than ``max_separation_m`` (the tethers' reach, and the estimates'
error) are a position fault that names no drone (a drift no single fix betrays, or both GPS
at fault): the mission lands both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mav_master.config import GeometryConfig
from mav_master.estimation.estimator import DroneEstimator, formation_heading
from mav_master.estimation.fix_steps import FixSteps


@dataclass(frozen=True)
class GpsEvent:
    """Drone ``sysid``'s GPS glitched (``glitch`` True) or fits again, at ``t_s``; its fix
    was then ``off_m`` from the estimate."""

    sysid: int
    glitch: bool
    t_s: float
    off_m: float


class PairGeometry:
    """The geometry of drones ``estimators`` (master, the left one, first)."""

    def __init__(
        self,
        config: GeometryConfig,
        estimators: dict[int, DroneEstimator],
        width_m: float,
    ) -> None:
        self.config = config
        self.estimators = estimators
        self.width_m = width_m  # the pair's shape: side by side, this far apart
        self.events: list[GpsEvent] = []
        # Each rejected fix's horizontal offset from where the other's fix and the shape put
        # it, since one last fitted; while a glitch is held, each fix's from where the other's
        # estimate and the shape put it.
        self._rejected: dict[int, list[np.ndarray]] = {sysid: [] for sysid in estimators}
        self._witness: dict[int, list[np.ndarray]] = {sysid: [] for sysid in estimators}
        # Each drone's fixes against their velocities, each GPS epoch once; and each fix's
        # offset from where the other's fix and the shape put it, the last witness_fixes.
        self._steps = {sysid: FixSteps(config.step_fixes) for sysid in estimators}
        self._stepped_us = dict.fromkeys(estimators, 0)
        self._recent: dict[int, list[np.ndarray]] = {sysid: [] for sysid in estimators}
        # A glitch just named: the steps of each fix since (None before there is one).
        self._measuring: dict[int, list[np.ndarray | None]] = {}

    def after_fix(self, sysid: int, t_s: float) -> None:
        """Drone ``sysid``'s estimator has just been given a GPS fix."""
        estimator, other, cfg = self.estimators[sysid], self._other(sysid), self.config
        fresh = estimator.fix_time_us > self._stepped_us[sysid]
        if fresh:
            self._stepped_us[sysid] = estimator.fix_time_us
            self._steps[sysid].add(
                estimator.fix_time_us / 1e6,
                estimator.fix_ned_m[:2],
                estimator.fix_vel_ne_mps,
                estimator.fix_sigma_m,
            )
            if sysid in self._measuring:
                self._measure_step(sysid)
        rejected = self._rejected[sysid]
        if estimator.rejections_in_row == 0:
            rejected.clear()
        if not self._vouches(other):
            return
        if estimator.glitch_ned_m is not None:
            self._test_held(sysid, t_s)
            return
        if fresh or estimator.rejections_in_row:
            off_ne_m = self._off_shape(sysid, estimator.fix_ned_m, other.fix_ned_m)
            if fresh:
                recent = self._recent[sysid]
                recent.append(off_ne_m)
                del recent[: -cfg.witness_fixes]
            if estimator.rejections_in_row:
                rejected.append(off_ne_m)
        least_m = cfg.glitch_min_m * max(estimator.noise_scale, other.noise_scale)
        if (
            estimator.noise_measured
            and other.noise_measured
            and estimator.rejections_in_row >= cfg.glitch_fixes
            and estimator.rejected_off_m >= least_m
            and len(rejected) >= cfg.glitch_fixes
            and float(np.linalg.norm(np.mean(rejected, axis=0))) >= least_m
            and self.shape_off_m(sysid, estimator.pos_ned_m) <= cfg.shape_tolerance_m
        ):
            estimator.hold_glitch()
            self._named(sysid, t_s, estimator.fix_off_m)
        elif fresh and estimator.rejections_in_row == 0 and self._stepped(sysid):
            glitch_ne_m = np.mean(self._recent[sysid], axis=0)
            estimator.measure_glitch(glitch_ne_m)
            self._named(sysid, t_s, float(np.linalg.norm(glitch_ne_m)))

    def _named(self, sysid: int, t_s: float, off_m: float) -> None:
        """A glitch named on drone ``sysid``: held, it is tested afresh."""
        self._witness[sysid] = []
        self._measuring[sysid] = []
        self.events.append(GpsEvent(sysid, True, t_s, off_m))

    def _measure_step(self, sysid: int) -> None:
        """A glitch just named, measured by its longest step over ``step_fixes`` fixes."""
        seen, steps = self._measuring[sysid], self._steps[sysid]
        seen.append(steps.step_ne_m)
        if len(seen) < self.config.step_fixes:
            return
        del self._measuring[sysid]
        found = [step for step in seen if step is not None]
        if found and self.estimators[sysid].glitch_ned_m is not None:
            self.estimators[sysid].measure_glitch(max(found, key=np.linalg.norm))
            self._witness[sysid] = []
        steps.clear()

    def _stepped(self, sysid: int) -> bool:
        """Drone ``sysid``'s fixes stepped, and the other's did not, and the other's fixes
        put them as far out of the shape as the step (see the module)."""
        estimator, other, cfg = self.estimators[sysid], self._other(sysid), self.config
        mine, theirs = self._steps[sysid], self._steps[self._other_sysid(sysid)]
        step, other_step = mine.step_ne_m, theirs.step_ne_m
        recent = self._recent[sysid]
        if (
            step is None
            or other_step is None
            or len(recent) < cfg.witness_fixes
            or not (estimator.noise_measured and other.noise_measured)
        ):
            return False
        least_m = max(cfg.glitch_min_m, mine.least_step_m(cfg.step_sigmas))
        other_least_m = theirs.least_step_m(cfg.step_sigmas)
        return (
            float(np.linalg.norm(step)) >= least_m
            and float(np.linalg.norm(other_step)) < other_least_m
            and float(np.linalg.norm(np.mean(recent, axis=0) - step)) <= cfg.shape_tolerance_m
        )

    def _test_held(self, sysid: int, t_s: float) -> None:
        """The held glitch against the other drone (see the module)."""
        estimator, cfg = self.estimators[sysid], self.config
        witness = self._witness[sysid]
        witness.append(self._off_shape(sysid, estimator.fix_ned_m))
        del witness[: -cfg.witness_fixes]
        if len(witness) < cfg.witness_fixes:
            return
        fixes_off_ne_m = np.mean(witness, axis=0)
        if float(np.linalg.norm(fixes_off_ne_m)) <= cfg.shape_tolerance_m:
            estimator.release_glitch()
            witness.clear()
            self._steps[sysid].clear()  # the glitch's end is a step back, not a new glitch
            self._measuring.pop(sysid, None)
            self.events.append(GpsEvent(sysid, False, t_s, estimator.fix_off_m))
        elif self.shape_off_m(sysid, estimator.pos_ned_m) > cfg.shape_tolerance_m:
            estimator.measure_glitch(fixes_off_ne_m)
            witness.clear()

    def shape_off_m(self, sysid: int, pos_ned_m: np.ndarray) -> float:
        """How far, horizontally, ``pos_ned_m`` lies from where the other drone's estimate and
        the pair's shape put drone ``sysid``."""
        return float(np.linalg.norm(self._off_shape(sysid, pos_ned_m)))

    def _off_shape(
        self, sysid: int, pos_ned_m: np.ndarray, other_ned_m: np.ndarray | None = None
    ) -> np.ndarray:
        """``pos_ned_m`` less where the shape puts drone ``sysid`` from the other drone at
        ``other_ned_m`` (default: its estimate), horizontally."""
        heading = formation_heading(list(self.estimators.values()))
        across = np.array([-math.sin(heading), math.cos(heading)])  # to the right
        side = -1.0 if sysid == next(iter(self.estimators)) else 1.0  # the master on the left
        other = self._other(sysid).pos_ned_m if other_ned_m is None else other_ned_m
        return pos_ned_m[:2] - (other[:2] + side * self.width_m * across)

    def _vouches(self, other: DroneEstimator) -> bool:
        """The other drone can vouch for the shape: its fixes fit, and both headings known."""
        return (
            other.initialised
            and other.rejections_in_row == 0
            and other.glitch_ned_m is None
            and all(e.attitude_rad is not None for e in self.estimators.values())
        )

    def _other(self, sysid: int) -> DroneEstimator:
        return self.estimators[self._other_sysid(sysid)]

    def _other_sysid(self, sysid: int) -> int:
        return next(s for s in self.estimators if s != sysid)

    def separation_m(self) -> float:
        a, b = (e.pos_ned_m for e in self.estimators.values())
        return float(np.linalg.norm(a - b))
