"""A trained policy in its flight form: numpy arrays in one ``.npz``, read without torch.

Training writes ``policy.pt`` (torch's form, for the lab) and ``policy.npz`` beside it;
``mav-master export`` writes the second from the first. The flight form holds, for each agent
of its layout (agents.py), the online network's three layers and the normaliser's mean and
whitening matrix, with the layout's name, the state frame it was trained in and its format
version. A file of another format, layout or frame is refused with a sentence.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from mav_common.errors import UserError
from mav_master.policy.actions import Action
from mav_master.policy.agents import LAYOUTS
from mav_master.policy.policies import Situation

FORMAT = 1
SUFFIX = ".npz"
LAYERS = 3  # obs -> hidden -> hidden -> actions, ReLU between (ddqn.QNetwork)
CLIP = 10.0  # a whitened input is clipped to +-CLIP


def whiten(x: np.ndarray, mean: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """An observation as the networks see it: centred, whitened, clipped, float32."""
    return np.clip((x - mean) @ matrix.T, -CLIP, CLIP).astype(np.float32)


def flight_form(path: Path) -> Path:
    """The flight form of the policy at ``path``: the ``.npz`` beside a ``.pt``, else itself."""
    return path.with_suffix(SUFFIX) if path.suffix == ".pt" else path


class Agent:
    """One agent's network and normaliser, as numpy arrays."""

    def __init__(self, mean: np.ndarray, matrix: np.ndarray, layers: list[tuple]) -> None:
        self.mean = mean
        self.matrix = matrix
        # (weight [out, in], bias [out]) of each Linear, trained in float32 and evaluated in
        # float64: the rounding left is torch's own, within 1e-5 of these values.
        self.layers = [(w.astype(np.float64), b.astype(np.float64)) for w, b in layers]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        x = whiten(obs, self.mean, self.matrix).astype(np.float64)
        for i, (weight, bias) in enumerate(self.layers):
            x = x @ weight.T + bias
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        return x

    def greedy(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.q_values(obs)))


def flight_arrays(
    layout: str, frame: str, agents: list[tuple[np.ndarray, np.ndarray, list[tuple]]]
) -> dict[str, np.ndarray]:
    """The flight form's arrays: each agent's (mean, whitening matrix, layers)."""
    arrays = {
        "format": np.array(FORMAT),
        "layout": np.array(layout),
        "frame": np.array(frame),
        "agents": np.array(len(agents)),
    }
    for k, (mean, matrix, layers) in enumerate(agents):
        arrays[f"agent{k}_mean"] = np.asarray(mean, dtype=np.float64)
        arrays[f"agent{k}_whiten"] = np.asarray(matrix, dtype=np.float64)
        for i, (weight, bias) in enumerate(layers):
            arrays[f"agent{k}_weight{i}"] = np.asarray(weight, dtype=np.float32)
            arrays[f"agent{k}_bias{i}"] = np.asarray(bias, dtype=np.float32)
    return arrays


class LearnedPolicy:
    """A trained policy, flown from its flight form (``path``, or the ``.npz`` beside it).

    A master policy picks the pair's action from the 14-D state; an independent one lets each
    drone's agent pick its own forward/backward from its share of the state. The file records
    the state frame it was trained in, and is refused in any other.
    """

    def __init__(self, path: Path, frame: str) -> None:
        npz = flight_form(path)
        if not npz.is_file():
            if path.is_file() and npz != path:
                raise UserError(
                    f"{path} has no flight form beside it ({npz.name}): "
                    f"write it with 'mav-master export {path}'"
                )
            raise UserError(f"no policy file {path}: use 'scripted', 'default' or a path")
        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            raise UserError(
                f"{npz} is not a policy file: not a readable .npz, or damaged"
            ) from None
        try:
            version = int(arrays["format"])
            if version != FORMAT:
                raise UserError(
                    f"{npz} is a policy file of format {version}, and this master reads "
                    f"format {FORMAT}: export it again from its .pt"
                )
            self.layout = LAYOUTS[str(arrays["layout"])]
            trained_frame = str(arrays["frame"])
            self.agents = [self._agent(arrays, k, d) for k, d in enumerate(self.layout.obs_dims)]
        except KeyError as missing:
            raise UserError(
                f"{npz} is an .npz, but not a policy file of this project (no {missing})"
            ) from None
        except (ValueError, TypeError, IndexError) as bad:
            raise UserError(
                f"{npz} is an .npz, but not a policy file of this project ({bad})"
            ) from None
        if trained_frame != frame:
            raise UserError(
                f"{npz} learned its state in the {trained_frame!r} frame, but this master "
                f"builds its state in the {frame!r} frame (master.toml [state] frame, or the "
                "scenario's frame for eval)"
            )
        self.name = str(path)
        self.action_mode = self.layout.env_action_mode

    def _agent(self, arrays: dict[str, np.ndarray], k: int, obs_dim: int) -> Agent:
        layers = [
            (arrays[f"agent{k}_weight{i}"], arrays[f"agent{k}_bias{i}"]) for i in range(LAYERS)
        ]
        mean, matrix = arrays[f"agent{k}_mean"], arrays[f"agent{k}_whiten"]
        width = obs_dim
        for weight, bias in layers:
            if weight.ndim != 2 or weight.shape[1] != width or bias.shape != weight.shape[:1]:
                raise ValueError(f"agent {k}'s layers do not chain")
            width = weight.shape[0]
        if width != self.layout.n_actions or mean.shape != (obs_dim,):
            raise ValueError(f"agent {k} does not fit the {self.layout.name} layout")
        if matrix.shape != (obs_dim, obs_dim):
            raise ValueError(f"agent {k}'s whitening matrix is not {obs_dim} x {obs_dim}")
        if not all(np.isfinite(a).all() for a in (mean, matrix, *(x for lb in layers for x in lb))):
            raise ValueError(f"agent {k} holds a value that is not finite")
        return Agent(mean, matrix, layers)

    def q_values(self, observation: np.ndarray) -> list[np.ndarray]:
        """Each agent's action values for its share of ``observation``."""
        parts = self.layout.split(observation)
        return [agent.q_values(part) for agent, part in zip(self.agents, parts, strict=True)]

    def act(self, observation: np.ndarray, situation: Situation) -> Action | np.ndarray:
        parts = self.layout.split(observation)
        return self.layout.join(
            [agent.greedy(part) for agent, part in zip(self.agents, parts, strict=True)]
        )
