"""Double DQN (§II.A), read top to bottom: network, replay buffer, normaliser, agent.

The target is true Double DQN: the online network picks the next action, the target network
scores it. By default the agent learns after each episode from what the episode gathered, and
the target network is refreshed every ``target_update_episodes`` episodes (the paper's
schedule); ``per_step_updates`` learns after every step instead.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from mav_master.lab.learner_config import DdqnConfig
from mav_master.policy.policy_file import whiten

VARIANCE_FLOOR = 1e-6  # whitening: no direction is scaled up beyond 1e3 of the largest one


class QNetwork(nn.Module):
    def __init__(self, obs_dim: int, n_actions: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, n_actions),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class Batch(NamedTuple):
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor


class ReplayBuffer:
    """A ring of transitions, stored raw; normalised when sampled."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.dones = np.zeros(capacity, np.float32)
        self.size = 0
        self.next = 0

    def add(
        self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, done: bool
    ) -> None:
        i = self.next
        self.obs[i], self.actions[i], self.rewards[i] = obs, action, reward
        self.next_obs[i], self.dones[i] = next_obs, float(done)
        self.next = (i + 1) % len(self.obs)
        self.size = min(self.size + 1, len(self.obs))

    def sample(self, batch_size: int, rng: np.random.Generator, norm: RunningNorm) -> Batch:
        idx = rng.integers(0, self.size, batch_size)
        return Batch(
            torch.as_tensor(norm(self.obs[idx])),
            torch.as_tensor(self.actions[idx]),
            torch.as_tensor(self.rewards[idx]),
            torch.as_tensor(norm(self.next_obs[idx])),
            torch.as_tensor(self.dones[idx]),
        )

    def state_dict(self) -> dict[str, object]:
        n = self.size
        return {
            "obs": self.obs[:n].copy(),
            "next_obs": self.next_obs[:n].copy(),
            "actions": self.actions[:n].copy(),
            "rewards": self.rewards[:n].copy(),
            "dones": self.dones[:n].copy(),
            "next": self.next,
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        n = len(state["obs"])
        for name in ("obs", "next_obs", "actions", "rewards", "dones"):
            getattr(self, name)[:n] = state[name]
        self.size, self.next = n, int(state["next"])


class RunningNorm:
    """Observation whitening by a running mean and covariance (Welford).

    Whitening, not per-feature scaling: what tells the goal's side is the small difference of
    two large, nearly equal inputs (the drones' distances to the goal, their positions), and
    decorrelating the inputs gives such differences a unit scale of their own.
    """

    def __init__(self, dim: int) -> None:
        self.mean = np.zeros(dim)
        self.m2 = np.zeros((dim, dim))
        self.count = 0
        self._matrix = np.eye(dim)
        self._matrix_count = 0

    def update(self, x: np.ndarray) -> None:
        self.count += 1
        delta = x - self.mean
        self.mean += delta / self.count
        self.m2 += np.outer(delta, x - self.mean)

    def matrix(self) -> np.ndarray:
        """The ZCA whitening matrix of the covariance so far (identity before two samples)."""
        if self._matrix_count != self.count and self.count >= 2:
            values, vectors = np.linalg.eigh(self.m2 / (self.count - 1))
            values = np.maximum(values, VARIANCE_FLOOR * max(values.max(), 1.0))
            self._matrix = (vectors / np.sqrt(values)) @ vectors.T
            self._matrix_count = self.count
        return self._matrix

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return whiten(x, self.mean, self.matrix())

    def state_dict(self) -> dict[str, object]:
        return {"mean": self.mean.copy(), "m2": self.m2.copy(), "count": self.count}

    def load_state_dict(self, state: dict[str, object]) -> None:
        mean = np.array(state["mean"], dtype=float)
        m2 = np.array(state["m2"], dtype=float)
        if mean.shape != self.mean.shape or m2.shape != self.m2.shape:
            raise ValueError(f"normaliser of shape {m2.shape}, not {self.m2.shape}")
        self.mean, self.m2, self.count = mean, m2, int(state["count"])
        self._matrix_count = 0


def greedy_action(net: nn.Module, norm: RunningNorm, obs: np.ndarray) -> int:
    """The action ``net`` values most for one raw observation."""
    with torch.no_grad():
        return int(net(torch.as_tensor(norm(obs)).unsqueeze(0)).argmax(dim=1).item())


def double_dqn_target(
    online: nn.Module,
    target: nn.Module,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """r + gamma * Q_target(s', argmax_a' Q_online(s', a')) for transitions that go on."""
    with torch.no_grad():
        best = online(next_obs).argmax(dim=1, keepdim=True)
        value = target(next_obs).gather(1, best).squeeze(1)
        return rewards + gamma * (1.0 - dones) * value


class DdqnAgent:
    def __init__(self, obs_dim: int, n_actions: int, config: DdqnConfig) -> None:
        self.config = config
        self.n_actions = n_actions
        self.online = QNetwork(obs_dim, n_actions, config.hidden)
        self.target = QNetwork(obs_dim, n_actions, config.hidden)
        self.target.load_state_dict(self.online.state_dict())
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.learning_rate)
        self.buffer = ReplayBuffer(config.buffer_size, obs_dim)
        self.norm = RunningNorm(obs_dim)

    def act(self, obs: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
        if rng.random() < epsilon:
            return int(rng.integers(self.n_actions))
        return self.greedy(obs)

    def greedy(self, obs: np.ndarray) -> int:
        return greedy_action(self.online, self.norm, obs)

    def update(self, rng: np.random.Generator) -> float:
        """One gradient step on a sampled batch; returns the Huber loss."""
        c = self.config
        batch = self.buffer.sample(c.batch_size, rng, self.norm)
        target = double_dqn_target(
            self.online,
            self.target,
            batch.rewards * c.reward_scale,
            batch.next_obs,
            batch.dones,
            c.gamma,
        )
        q = self.online(batch.obs).gather(1, batch.actions.unsqueeze(1)).squeeze(1)
        loss = nn.functional.huber_loss(q, target, delta=c.huber_delta)
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), c.max_grad_norm)
        self.optimizer.step()
        return float(loss.item())

    def snapshot(self) -> dict[str, object]:
        """What acting needs (the online network and the normaliser), for ``act_as``."""
        return {"online": self.online.state_dict(), "norm": self.norm.state_dict()}

    def act_as(self, snapshot: dict[str, object]) -> None:
        """Act from now on as the agent ``snapshot`` was taken of."""
        self.online.load_state_dict(snapshot["online"])
        self.norm.load_state_dict(snapshot["norm"])

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    def state_dict(self) -> dict[str, object]:
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "norm": self.norm.state_dict(),
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.norm.load_state_dict(state["norm"])

    def policy_state(self) -> dict[str, object]:
        """What a flight needs: the online network and the normalisation statistics."""
        norm = self.norm.state_dict()
        return {
            "online": self.online.state_dict(),
            # Plain lists, so that the file loads with torch.load(weights_only=True).
            "norm": {
                "mean": norm["mean"].tolist(),
                "m2": norm["m2"].tolist(),
                "count": norm["count"],
            },
            "hidden": self.config.hidden,
            "n_actions": self.n_actions,
        }
