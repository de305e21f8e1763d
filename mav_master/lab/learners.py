"""Who learns: the master alone (the paper's method), or two independent agents (its foil).

The master sees the 14-D state and picks one of three actions for the pair. Each independent
agent picks forward or backward for its own drone only, seeing either its own drone's 7-D
state (``independent``) or the whole 14-D state (``independent-shared``, which separates the
architecture from the information); all get the same team reward and the same budget.
Who sees what is the layout's (policy/agents.py, which flight reads too); a learner adds its agents,
each agent's share of a demonstrated action, and the mirror image of a transition.
"""

from __future__ import annotations

import numpy as np

from mav_master.estimation.estimator import PairObservation, mirror_state
from mav_master.lab.ddqn import DdqnAgent
from mav_master.lab.learner_config import DdqnConfig
from mav_master.policy.actions import MIRRORED, Action
from mav_master.policy.agents import IndependentLayout, IndependentSharedLayout, MasterLayout

# Each drone's forward (0) or backward (1) in a pair action (for demonstrations).
_WHEELS = {Action.FORWARD: (0, 0), Action.RIGHT: (0, 1), Action.LEFT: (1, 0)}


class MasterLearner(MasterLayout):
    def __init__(self, config: DdqnConfig) -> None:
        self.agents = [DdqnAgent(d, self.n_actions, config) for d in self.obs_dims]

    @staticmethod
    def own_actions(action: Action) -> list[int]:
        """Each agent's share of a pair action (for demonstrations)."""
        return [int(action)]

    @staticmethod
    def mirror(parts: list[np.ndarray]) -> list[np.ndarray]:
        """The agents' observations of the pair's mirror image across its heading."""
        return [PairObservation.mirror(parts[0])]

    @staticmethod
    def mirror_actions(actions: list[int]) -> list[int]:
        return [int(MIRRORED[Action(actions[0])])]


class IndependentLearner(IndependentLayout, MasterLearner):
    """Two agents, each seeing its own drone's 7-D state."""

    @staticmethod
    def own_actions(action: Action) -> list[int]:
        return list(_WHEELS[action])

    @staticmethod
    def mirror(parts: list[np.ndarray]) -> list[np.ndarray]:
        """In the mirror image the drones swap sides: each agent sees the other's mirrored."""
        return [mirror_state(parts[1]), mirror_state(parts[0])]

    @staticmethod
    def mirror_actions(actions: list[int]) -> list[int]:
        return [actions[1], actions[0]]


class IndependentSharedLearner(IndependentSharedLayout, IndependentLearner):
    """Two agents, each seeing the whole 14-D state and choosing its own drone's wheel."""

    @staticmethod
    def mirror(parts: list[np.ndarray]) -> list[np.ndarray]:
        """The drones swap sides in the mirror image; both see the mirrored pair."""
        return [PairObservation.mirror(parts[1]), PairObservation.mirror(parts[0])]


Learner = MasterLearner | IndependentLearner | IndependentSharedLearner
LEARNERS: dict[str, type[Learner]] = {
    cls.name: cls for cls in (MasterLearner, IndependentLearner, IndependentSharedLearner)
}
