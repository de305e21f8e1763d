"""How a policy's agents share the pair: which part of the 14-D state each sees, and how their
choices make the pair's move.

The master (the paper's method) is one agent that sees the whole state and picks one of three
actions for the pair. Each independent agent (its foil) picks forward or backward for its own
drone, seeing its own drone's 7-D state (``independent``) or the whole state
(``independent-shared``). A policy file names its layout; the lab's learners learn in them.
"""

from __future__ import annotations

import numpy as np

from mav_master.policy.actions import Action


class MasterLayout:
    name = "master"
    env_action_mode = "master"  # the env's action: one Action for the pair
    obs_dims: tuple[int, ...] = (14,)
    n_actions = 3

    @staticmethod
    def split(obs: np.ndarray) -> list[np.ndarray]:
        """Each agent's share of the observation."""
        return [obs]

    @staticmethod
    def join(actions: list[int]) -> Action | np.ndarray:
        """The pair's move from each agent's choice."""
        return Action(actions[0])


class IndependentLayout(MasterLayout):
    name = "independent"
    env_action_mode = "wheels"  # the env's action: each drone's forward (0) or backward (1)
    obs_dims = (7, 7)
    n_actions = 2

    @staticmethod
    def split(obs: np.ndarray) -> list[np.ndarray]:
        return [obs[:7], obs[7:]]

    @staticmethod
    def join(actions: list[int]) -> np.ndarray:
        return np.array(actions)


class IndependentSharedLayout(IndependentLayout):
    name = "independent-shared"
    obs_dims = (14, 14)

    @staticmethod
    def split(obs: np.ndarray) -> list[np.ndarray]:
        return [obs, obs]


Layout = type[MasterLayout]
LAYOUTS: dict[str, Layout] = {
    cls.name: cls for cls in (MasterLayout, IndependentLayout, IndependentSharedLayout)
}
