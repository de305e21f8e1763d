"""``mav-master train``: learn the master's policy with Double DQN in the lockstep world.

Each episode is seeded from the run's seed and its index, so the same seed gives the same run,
and a run resumed from a checkpoint repeats exactly what an uninterrupted one would have done.
Checkpoints hold everything (networks, optimisers, replay buffers, normalisers, RNG states,
history) and are written atomically every ``checkpoint_every`` episodes and at the end.
"""

from __future__ import annotations

import csv
import os
import tempfile
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mav_common.errors import UserError
from mav_master.env import MasterSlaveCarryEnv
from mav_master.learner_config import LearnerConfig
from mav_master.learners import LEARNERS, Learner
from mav_master.policies import ScriptedPolicy

LOG_COLUMNS = [
    "episode",
    "steps",
    "return",
    "outcome",
    "success",
    "moving_success",
    "epsilon",
    "loss",
]
CHECKPOINT = "checkpoint.pt"
DEMO_SEED_OFFSET = 500_000  # demonstration episodes are seeded apart from training ones
POLICY = "policy.pt"


def episode_seed(run_seed: int, episode: int) -> int:
    return run_seed * 1_000_003 + episode


def atomic_save(obj: object, path: Path) -> None:
    """Write to a temporary file beside ``path``, fsync it, and rename it into place."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@dataclass
class TrainResult:
    episodes: int
    history: list[dict[str, object]]
    out_dir: Path


def epsilon_at(episode: int, config: LearnerConfig) -> float:
    c = config.ddqn
    fraction = min(episode / max(c.epsilon_decay_episodes, 1), 1.0)
    return c.epsilon_start + fraction * (c.epsilon_end - c.epsilon_start)


def curriculum_options(episode: int, config: LearnerConfig) -> dict[str, float] | None:
    """The reset options of training episode ``episode``: with a curriculum, the farthest goal
    grows linearly from the scenario's nearest to its farthest over ``curriculum_episodes``."""
    n = config.train.curriculum_episodes
    if n <= 0 or episode >= n:
        return None
    sc = config.scenario
    near, far = sc.goal_distance_min_m, sc.goal_distance_max_m
    return {"goal_distance_max_m": near + (far - near) * (episode + 1) / n}


def train(
    config: LearnerConfig,
    out_dir: Path,
    episodes: int,
    seed: int,
    learner_name: str = "master",
    resume: bool = False,
    progress: bool = True,
) -> TrainResult:
    torch.set_num_threads(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)  # before the networks are built: their first weights come from it
    rng = np.random.default_rng(seed)
    learner = LEARNERS[learner_name](config.ddqn)
    env = MasterSlaveCarryEnv(config, action_mode=learner.env_action_mode)
    history: list[dict[str, object]] = []
    start = 0
    if resume:
        start, history = _restore(out_dir / CHECKPOINT, learner, rng, seed, learner_name)
    elif (out_dir / CHECKPOINT).exists():
        raise UserError(f"{out_dir} holds a run already: use --resume, or another --out")
    else:
        _demonstrate(env, learner, config.ddqn.demo_episodes, seed)
    _rewrite_log(out_dir / "log.csv", history)
    from torch.utils.tensorboard import SummaryWriter  # the heavy import, once it is needed

    writer = SummaryWriter(out_dir / "tensorboard", purge_step=start)
    bar = _progress(progress, start, episodes)
    window = deque(
        (int(h["success"]) for h in history[-config.train.success_window :]),
        maxlen=config.train.success_window,
    )
    try:
        for episode in range(start, episodes):
            row = _episode(env, learner, config, rng, episode, seed)
            window.append(int(row["success"]))
            row["moving_success"] = sum(window) / len(window)
            history.append(row)
            _append_log(out_dir / "log.csv", row)
            for key in ("return", "steps", "moving_success", "epsilon", "loss"):
                writer.add_scalar(f"train/{key}", float(row[key]), episode)
            bar.set_postfix(
                ep=episode + 1,
                ret=f"{row['return']:.0f}",
                success=f"{row['moving_success']:.0%}",
                eps=f"{row['epsilon']:.2f}",
            )
            bar.update(1)
            done = episode + 1
            if done % config.train.checkpoint_every == 0 or done == episodes:
                _checkpoint(out_dir, learner, rng, done, history, seed, learner_name)
    finally:
        bar.close()
        writer.close()
    atomic_save(
        {
            "learner": learner_name,
            "frame": config.scenario.frame,
            "agents": [a.policy_state() for a in learner.agents],
        },
        out_dir / POLICY,
    )
    plot_returns(history, out_dir / "rewards.png")
    return TrainResult(len(history), history, out_dir)


def _episode(
    env, learner, config: LearnerConfig, rng, episode: int, seed: int
) -> dict[str, object]:  # noqa: ANN001
    c = config.ddqn
    epsilon = epsilon_at(episode, config)
    obs, _ = env.reset(
        seed=episode_seed(seed, episode), options=curriculum_options(episode, config)
    )
    parts = _first_observation(learner, obs)
    total, steps, losses, owed = 0.0, 0, [], 0.0
    done = False
    info: dict[str, object] = {}
    oracle = ScriptedPolicy()
    while not done:
        if rng.random() < epsilon * c.guided_exploration:
            # A guided exploring step: the oracle's action, as each agent's share of it.
            actions = learner.own_actions(oracle.act(obs, env.situation()))
        else:
            explore = epsilon * (1.0 - c.guided_exploration)
            actions = [a.act(p, explore, rng) for a, p in zip(learner.agents, parts, strict=True)]
        obs, reward, terminated, truncated, info = env.step(learner.join(actions))
        parts = _record(learner, parts, actions, reward, obs, terminated)
        total, steps = total + reward, steps + 1
        done = terminated or truncated
        if c.per_step_updates:
            owed += c.updates_per_step
            losses += _learn(learner, rng, int(owed), c.learning_starts)
            owed -= int(owed)
    if not c.per_step_updates:
        losses += _learn(learner, rng, round(steps * c.updates_per_step), c.learning_starts)
    if (episode + 1) % c.target_update_episodes == 0:
        for agent in learner.agents:
            agent.sync_target()
    return {
        "episode": episode + 1,
        "steps": steps,
        "return": round(total, 3),
        "outcome": info.get("outcome"),
        "success": int(info.get("outcome") == "goal"),
        "moving_success": 0.0,
        "epsilon": round(epsilon, 4),
        "loss": round(float(np.mean(losses)), 6) if losses else 0.0,
    }


def _demonstrate(env: MasterSlaveCarryEnv, learner: Learner, episodes: int, seed: int) -> None:
    """Put ``episodes`` of the scripted oracle's flying into every agent's replay buffer."""
    oracle = ScriptedPolicy()
    for k in range(episodes):
        obs, _ = env.reset(seed=episode_seed(seed, DEMO_SEED_OFFSET + k))
        parts = _first_observation(learner, obs)
        done = False
        while not done:
            own = learner.own_actions(oracle.act(obs, env.situation()))
            obs, reward, terminated, truncated, _ = env.step(learner.join(own))
            parts = _record(learner, parts, own, reward, obs, terminated)
            done = terminated or truncated


def _first_observation(learner: Learner, obs: np.ndarray) -> list[np.ndarray]:
    parts = learner.split(obs)
    for agent, part in zip(learner.agents, parts, strict=True):
        agent.norm.update(part)
    return parts


def _record(
    learner: Learner,
    parts: list[np.ndarray],
    actions: list[int],
    reward: float,
    obs: np.ndarray,
    terminated: bool,
) -> list[np.ndarray]:
    """Store each agent's transition to ``obs``; returns each agent's share of ``obs``."""
    next_parts = learner.split(obs)
    for agent, part, action, nxt in zip(learner.agents, parts, actions, next_parts, strict=True):
        agent.buffer.add(part, action, reward, nxt, terminated)
        agent.norm.update(nxt)
    return next_parts


def _learn(
    learner: Learner, rng: np.random.Generator, updates: int, learning_starts: int
) -> list[float]:
    losses = []
    for agent in learner.agents:
        if agent.buffer.size < learning_starts:
            continue
        losses += [agent.update(rng) for _ in range(updates)]
    return losses


def _checkpoint(
    out_dir: Path,
    learner: Learner,
    rng: np.random.Generator,
    done: int,
    history: list[dict[str, object]],
    seed: int,
    name: str,
) -> None:
    atomic_save(
        {
            "episode": done,
            "seed": seed,
            "learner": name,
            "agents": [a.state_dict() for a in learner.agents],
            "numpy_rng": rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "history": history,
        },
        out_dir / CHECKPOINT,
    )


def _restore(
    path: Path, learner: Learner, rng: np.random.Generator, seed: int, name: str
) -> tuple[int, list[dict[str, object]]]:
    if not path.exists():
        raise UserError(f"nothing to resume: {path} does not exist")
    try:
        state = torch.load(path, weights_only=False)
    except Exception as exc:  # a torn or foreign file: say so, never start afresh silently
        raise UserError(f"cannot read the checkpoint {path}: {exc}") from None
    if state["seed"] != seed or state["learner"] != name:
        raise UserError(
            f"{path} is a {state['learner']} run with seed {state['seed']}, "
            f"not {name} with seed {seed}"
        )
    for agent, agent_state in zip(learner.agents, state["agents"], strict=True):
        agent.load_state_dict(agent_state)
    rng.bit_generator.state = state["numpy_rng"]
    torch.set_rng_state(state["torch_rng"])
    return int(state["episode"]), list(state["history"])


def _rewrite_log(path: Path, history: list[dict[str, object]]) -> None:
    """The CSV as of the checkpoint: rows past it (from a killed run) are dropped."""
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, LOG_COLUMNS)
        writer.writeheader()
        writer.writerows(history)


def _append_log(path: Path, row: dict[str, object]) -> None:
    with open(path, "a", newline="") as fh:
        csv.DictWriter(fh, LOG_COLUMNS).writerow(row)


def _progress(enabled: bool, start: int, total: int) -> tqdm:
    return tqdm(total=total, initial=start, unit="ep", disable=not enabled, dynamic_ncols=True)


def plot_returns(history: list[dict[str, object]], out_png: Path, window: int = 20) -> None:
    """Reward per episode with its moving average: the paper's Fig. 4."""
    from flightsim.plot import plt

    returns = np.array([float(h["return"]) for h in history])
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(np.arange(1, len(returns) + 1), returns, lw=0.8, alpha=0.5, label="episode return")
    if len(returns) >= window:
        moving = np.convolve(returns, np.ones(window) / window, mode="valid")
        ax.plot(np.arange(window, len(returns) + 1), moving, lw=2, label=f"moving mean ({window})")
    ax.set_xlabel("episode")
    ax.set_ylabel("reward")
    ax.set_title("Rewards per episode of training (cf. the paper's Fig. 4)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
