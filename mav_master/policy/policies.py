"""Who picks the action: the scripted oracle, or a policy trained with Double DQN."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from mav_common.geo import wrap_pi
from mav_master.config import MasterConfig
from mav_master.policy.actions import Action

if TYPE_CHECKING:  # the estimator brings filterpy and scipy: not for `mav-master --help`
    from mav_master.estimation.estimator import DroneEstimator


@dataclass(frozen=True)
class Situation:
    """The geometry a decision is made in, from the master's estimate (NED from home)."""

    midpoint_ne_m: tuple[float, float]
    heading_rad: float
    goal_ne_m: tuple[float, float]
    goal_radius_m: float
    turn_rad: float

    @property
    def bearing_error_rad(self) -> float:
        """How far the goal lies to the right (+) of the pair's heading."""
        dn = self.goal_ne_m[0] - self.midpoint_ne_m[0]
        de = self.goal_ne_m[1] - self.midpoint_ne_m[1]
        return wrap_pi(math.atan2(de, dn) - self.heading_rad)

    @property
    def distance_m(self) -> float:
        return math.dist(self.midpoint_ne_m, self.goal_ne_m)

    @classmethod
    def of(
        cls, estimators: list[DroneEstimator], goal_ned_m: np.ndarray, config: MasterConfig
    ) -> Situation:
        """The pair's situation from the left and right drones' estimates."""
        from mav_master.estimation.estimator import formation_heading

        mid = (estimators[0].pos_ned_m + estimators[1].pos_ned_m) / 2.0
        return cls(
            (float(mid[0]), float(mid[1])),
            formation_heading(estimators),
            (float(goal_ned_m[0]), float(goal_ned_m[1])),
            config.mission.goal_radius_m,
            math.radians(config.actions.turn_deg),
        )


class Policy(Protocol):
    name: str
    action_mode: str  # "master": returns an Action; "wheels": each drone's forward/backward

    def act(self, observation: np.ndarray, situation: Situation) -> Action | np.ndarray:
        """The action for the paper's 14-D observation, in ``situation``."""


class ScriptedPolicy:
    """The geometric oracle: turn toward the goal, then go forward.

    It turns while the goal lies more than half a turn off the heading, unless the pair would
    pass within half the goal radius of the goal anyway.
    """

    name = "scripted"
    action_mode = "master"

    def act(self, observation: np.ndarray, situation: Situation) -> Action:
        error = situation.bearing_error_rad
        miss_m = situation.distance_m * abs(math.sin(error))
        off_course = abs(error) > situation.turn_rad / 2.0
        if off_course and (miss_m > situation.goal_radius_m / 2.0 or abs(error) > math.pi / 2):
            return Action.RIGHT if error > 0 else Action.LEFT
        return Action.FORWARD
