"""The Double-DQN target, on a hand-built case where it differs from max-Q; the whitening."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from mav_master.lab.ddqn import RunningNorm, double_dqn_target


class Fixed(nn.Module):
    """Q-values that do not depend on the observation."""

    def __init__(self, q: list[float]) -> None:
        super().__init__()
        self.q = torch.tensor([q])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q.expand(obs.shape[0], -1)


def test_the_online_network_picks_and_the_target_network_scores() -> None:
    online = Fixed([1.0, 5.0, 2.0])  # picks action 1
    target = Fixed([10.0, 3.0, 4.0])  # would have picked action 0 itself
    rewards, dones, gamma = torch.tensor([1.0, 1.0]), torch.tensor([0.0, 1.0]), 0.9
    y = double_dqn_target(online, target, rewards, torch.zeros(2, 4), dones, gamma)
    assert y[0].item() == pytest.approx(1.0 + 0.9 * 3.0)  # Q_target[argmax Q_online] = Q_target[1]
    vanilla = 1.0 + 0.9 * 10.0  # max over Q_target: what plain DQN would use
    assert y[0].item() != pytest.approx(vanilla)
    assert y[1].item() == 1.0  # a terminal transition does not bootstrap


def test_whitening_gives_a_small_difference_of_large_inputs_its_own_scale() -> None:
    """Two distances of about 8 m that differ by a few decimetres: the difference must count."""
    rng = np.random.default_rng(0)
    d = rng.uniform(6.0, 12.0, 4000)
    side = rng.normal(0.0, 0.3, 4000)
    samples = np.column_stack([d + side / 2, d - side / 2, rng.normal(0.0, 0.01, 4000)])
    norm = RunningNorm(3)
    for x in samples:
        norm.update(x)
    white = norm(samples)
    np.testing.assert_allclose(np.cov(white.T), np.eye(3), atol=0.05)
    # Per-feature scaling would leave the difference at about a fifth of a unit.
    assert np.std(white @ np.array([1.0, -1.0, 0.0])) > 1.0
    restored = RunningNorm(3)
    restored.load_state_dict(norm.state_dict())
    np.testing.assert_array_equal(restored(samples[:5]), white[:5])
    with pytest.raises(ValueError, match="shape"):
        RunningNorm(4).load_state_dict(norm.state_dict())
