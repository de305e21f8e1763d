"""The policy in its flight form (numpy) decides as the torch network it was exported from,
and a damaged or foreign flight form is refused with a sentence."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from mav_common.errors import UserError
from mav_master.lab.export import export_policy, load_torch_policy
from mav_master.lab.learner_config import load_learner
from mav_master.lab.train import train
from mav_master.policy.policy_choice import SHIPPED_POLICY
from mav_master.policy.policy_file import LearnedPolicy

FRAME = load_learner().scenario.frame
Q_TOLERANCE = 1e-5


def _torch_q(net: torch.nn.Module, norm, observations: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return net(torch.as_tensor(np.array([norm(o) for o in observations]))).numpy()


def _observations(policy: LearnedPolicy, n: int, seed: int) -> np.ndarray:
    """Random observations spread as the ones it was trained on: whitened, unit normal."""
    agent = policy.agents[0]
    z = np.random.default_rng(seed).normal(size=(n, agent.mean.size))
    return agent.mean + z @ np.linalg.inv(agent.matrix).T


def _both_q(shipped: Path) -> tuple[np.ndarray, np.ndarray]:
    """A shipped policy's Q-values in numpy and in torch, on 10,000 random observations."""
    flight = LearnedPolicy(shipped, FRAME)
    _, [(net, norm)] = load_torch_policy(shipped.with_suffix(".pt"))
    observations = _observations(flight, 10_000, seed=0)
    numpy_q = np.array([flight.q_values(o)[0] for o in observations])
    torch_q = _torch_q(net, norm, observations)
    assert (numpy_q.argmax(axis=1) == torch_q.argmax(axis=1)).all()
    assert len(set(numpy_q.argmax(axis=1))) == 3  # the observations reach every action
    return numpy_q, torch_q


def test_the_shipped_flight_form_decides_as_its_torch_network() -> None:
    """torch's float32 rounds each Q-value to about 1e-7 of its size, so the two forms agree
    within 1e-5 of it (1e-5 absolute below 1)."""
    numpy_q, torch_q = _both_q(SHIPPED_POLICY)
    assert (np.abs(numpy_q - torch_q) < Q_TOLERANCE * np.maximum(1.0, np.abs(torch_q))).all()


def test_an_independent_policy_exports_and_decides_as_its_networks(tmp_path) -> None:
    config = load_learner()
    config = dataclasses.replace(
        config,
        scenario=dataclasses.replace(config.scenario, max_steps=4),
        ddqn=dataclasses.replace(config.ddqn, demo_episodes=0),
    )
    train(config, tmp_path / "run", 1, seed=0, progress=False, learner_name="independent")
    pt = tmp_path / "run" / "policy.pt"
    assert (tmp_path / "run" / "policy.npz").is_file()  # training writes the flight form too
    out = export_policy(pt, tmp_path / "again.npz")
    flight = LearnedPolicy(out, FRAME)
    _, agents = load_torch_policy(pt)
    observations = np.random.default_rng(1).normal(size=(200, 14))
    for k, (net, norm) in enumerate(agents):
        part = observations[:, 7 * k : 7 * k + 7]
        numpy_q = np.array([flight.q_values(o)[k] for o in observations])
        assert np.abs(numpy_q - _torch_q(net, norm, part)).max() < Q_TOLERANCE
    assert flight.act(observations[0], None).shape == (2,)


def _damaged(tmp_path, **changes) -> UserError:
    with np.load(SHIPPED_POLICY) as data:
        arrays = {name: data[name] for name in data.files} | changes
    path = tmp_path / "damaged.npz"
    np.savez(path, **arrays)
    with pytest.raises(UserError) as caught:
        LearnedPolicy(path, FRAME)
    return caught.value


@pytest.mark.parametrize(
    ("changes", "said"),
    [
        ({"format": np.array(2)}, "format 2"),
        ({"layout": np.array("committee")}, "not a policy file of this project"),
        ({"frame": np.array("home")}, "learned its state in the 'home' frame"),
        ({"agent0_bias1": np.full(64, np.nan, dtype=np.float32)}, "not finite"),
        ({"agent0_weight2": np.zeros((3, 5), dtype=np.float32)}, "do not chain"),
    ],
    ids=["format", "layout", "frame", "nan", "shape"],
)
def test_a_damaged_or_foreign_flight_form_is_refused(tmp_path, changes, said) -> None:
    assert said in str(_damaged(tmp_path, **changes))
