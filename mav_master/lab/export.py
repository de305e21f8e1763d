"""A trained ``.pt`` policy (torch's form) read back, and its flight form written from it.

The flight form (policy/policy_file.py) holds what the torch form holds for flying: each agent's
online network and its normaliser, whose whitening matrix is computed here once.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mav_common.atomic import replace_whole
from mav_common.errors import UserError
from mav_master.lab.ddqn import QNetwork, RunningNorm
from mav_master.lab.learners import LEARNERS
from mav_master.policy.policy_file import SUFFIX, flight_arrays


def load_torch_policy(path: Path) -> tuple[dict, list[tuple[QNetwork, RunningNorm]]]:
    """The ``.pt`` file's record (learner, frame) and each agent's network and normaliser."""
    if not path.is_file():
        raise UserError(f"no policy file {path}")
    try:
        state = torch.load(path, weights_only=True)  # tensors and plain values only
    except Exception:  # a foreign or damaged file can fail anywhere in the unpickler
        raise UserError(
            f"{path} is not a policy file: not a readable torch file, or damaged"
        ) from None
    try:
        learner = LEARNERS[state["learner"]]
        agents = [
            _agent(a, obs_dim) for a, obs_dim in zip(state["agents"], learner.obs_dims, strict=True)
        ]
        if not isinstance(state.get("frame"), str):
            raise UserError(f"{path} records no state frame (it is older than frames: retrain it)")
    except (TypeError, KeyError, IndexError, ValueError, RuntimeError, AttributeError):
        raise UserError(f"{path} is a torch file, but not a policy file of this project") from None
    return state, agents


def _agent(state: dict, obs_dim: int) -> tuple[QNetwork, RunningNorm]:
    net = QNetwork(obs_dim, int(state["n_actions"]), int(state["hidden"]))
    net.load_state_dict(state["online"])
    net.eval()
    norm = RunningNorm(obs_dim)
    norm.load_state_dict(state["norm"])
    return net, norm


def export_policy(path: Path, out: Path | None = None) -> Path:
    """Write the flight form of the ``.pt`` policy at ``path`` (beside it by default)."""
    state, agents = load_torch_policy(path)
    out = out or path.with_suffix(SUFFIX)
    if out.suffix != SUFFIX:
        raise UserError(f"the flight form is an {SUFFIX} file, not {out.name}")
    arrays = flight_arrays(
        state["learner"],
        state["frame"],
        [
            (
                norm.mean,
                norm.matrix(),
                [
                    (layer.weight.detach().numpy(), layer.bias.detach().numpy())
                    for layer in net.net
                    if isinstance(layer, torch.nn.Linear)
                ],
            )
            for net, norm in agents
        ],
    )
    replace_whole(out, lambda tmp: np.savez(tmp, **arrays))
    return out
