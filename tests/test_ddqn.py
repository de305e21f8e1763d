"""The Double-DQN target, on a hand-built case where it differs from max-Q."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from mav_master.ddqn import double_dqn_target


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
