"""A trained policy file: each agent's online network and its normalisation statistics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mav_common.errors import UserError
from mav_master.actions import Action
from mav_master.ddqn import QNetwork, RunningNorm, greedy_action
from mav_master.learners import LEARNERS
from mav_master.policies import Situation


class LearnedPolicy:
    """A trained policy file: each agent's online network and its normalisation statistics.

    A master policy picks the pair's action from the 14-D state; an independent one lets each
    drone's agent pick its own forward/backward from its share of the state
    (mav_master/learners.py). The file records the state frame it was trained in, and is
    refused in any other.
    """

    def __init__(self, path: Path, frame: str) -> None:
        if not path.is_file():
            raise UserError(f"no policy file {path}: use 'scripted', 'default' or a path")
        try:
            state = torch.load(path, weights_only=True)  # tensors and plain values only
        except Exception:  # a foreign or damaged file can fail anywhere in the unpickler
            raise UserError(
                f"{path} is not a policy file: not a readable torch file, or damaged"
            ) from None
        try:
            self.learner = LEARNERS[state["learner"]]
            self.agents = [
                self._agent(a, obs_dim)
                for a, obs_dim in zip(state["agents"], self.learner.obs_dims, strict=True)
            ]
            trained_frame = state.get("frame")
        except (TypeError, KeyError, IndexError, ValueError, RuntimeError, AttributeError):
            raise UserError(
                f"{path} is a torch file, but not a policy file of this project"
            ) from None
        if trained_frame != frame:
            learned = (
                f"learned its state in the {trained_frame!r} frame"
                if isinstance(trained_frame, str)
                else "records no state frame (it is older than frames: retrain it)"
            )
            raise UserError(
                f"{path} {learned}, but this master builds its state in the {frame!r} frame "
                "(master.toml [state] frame, or the scenario's frame for eval)"
            )
        self.name = str(path)
        self.action_mode = self.learner.env_action_mode

    @staticmethod
    def _agent(state: dict, obs_dim: int) -> tuple[QNetwork, RunningNorm]:
        net = QNetwork(obs_dim, int(state["n_actions"]), int(state["hidden"]))
        net.load_state_dict(state["online"])
        net.eval()
        norm = RunningNorm(obs_dim)
        norm.load_state_dict(state["norm"])
        return net, norm

    def act(self, observation: np.ndarray, situation: Situation) -> Action | np.ndarray:
        parts = self.learner.split(observation)
        return self.learner.join(
            [
                greedy_action(net, norm, part)
                for (net, norm), part in zip(self.agents, parts, strict=True)
            ]
        )
