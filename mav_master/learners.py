"""Who learns: the master alone (the paper's method), or two independent agents (its foil).

The master sees the 14-D state and picks one of three actions for the pair. Each independent
agent sees its own drone's 7-D state and picks forward or backward for its own drone only;
both get the same team reward and the same budget.
"""

from __future__ import annotations

import numpy as np

from mav_master.actions import MIRRORED, Action
from mav_master.ddqn import DdqnAgent
from mav_master.estimator import PairObservation, mirror_state
from mav_master.learner_config import DdqnConfig


class MasterLearner:
    name = "master"
    env_action_mode = "master"

    def __init__(self, config: DdqnConfig) -> None:
        self.agents = [DdqnAgent(14, 3, config)]

    def split(self, obs: np.ndarray) -> list[np.ndarray]:
        return [obs]

    def join(self, actions: list[int]) -> int:
        return actions[0]

    def own_actions(self, action: Action) -> list[int]:
        """Each agent's share of a pair action (for demonstrations)."""
        return [int(action)]

    def mirror(self, parts: list[np.ndarray]) -> list[np.ndarray]:
        """The agents' observations of the pair's mirror image across its heading."""
        return [PairObservation.mirror(parts[0])]

    def mirror_actions(self, actions: list[int]) -> list[int]:
        return [int(MIRRORED[Action(actions[0])])]


class IndependentLearner:
    name = "independent"
    env_action_mode = "wheels"

    def __init__(self, config: DdqnConfig) -> None:
        self.agents = [DdqnAgent(7, 2, config), DdqnAgent(7, 2, config)]

    def split(self, obs: np.ndarray) -> list[np.ndarray]:
        return [obs[:7], obs[7:]]

    def join(self, actions: list[int]) -> np.ndarray:
        return np.array(actions)

    def own_actions(self, action: Action) -> list[int]:
        """Each drone's forward (0) or backward (1) in a pair action (for demonstrations)."""
        left, right = {Action.FORWARD: (0, 0), Action.RIGHT: (0, 1), Action.LEFT: (1, 0)}[action]
        return [left, right]

    def mirror(self, parts: list[np.ndarray]) -> list[np.ndarray]:
        """In the mirror image the drones swap sides: each agent sees the other's mirrored."""
        return [mirror_state(parts[1]), mirror_state(parts[0])]

    def mirror_actions(self, actions: list[int]) -> list[int]:
        return [actions[1], actions[0]]


Learner = MasterLearner | IndependentLearner
LEARNERS: dict[str, type[Learner]] = {cls.name: cls for cls in (MasterLearner, IndependentLearner)}
