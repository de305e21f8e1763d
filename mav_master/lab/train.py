"""``mav-master train``: learn the master's policy with Double DQN in the lockstep world.

Each episode is seeded from the run's seed and its index, so the same seed gives the same run,
and a run resumed from a checkpoint repeats exactly what an uninterrupted one would have done.
Episodes are flown in rounds, each with the networks as they were at the round's start, on
``--workers`` env processes at once; the trainer learns from them in episode order, so the
number of workers changes the wall time and nothing else.
Checkpoints hold everything (networks, optimisers, replay buffers, normalisers, RNG states,
history) and are written atomically every ``checkpoint_every`` episodes and at the end.
"""

from __future__ import annotations

import csv
import dataclasses
import multiprocessing
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mav_common.atomic import replace_whole
from mav_common.errors import UserError
from mav_master.lab.env import MasterSlaveCarryEnv
from mav_master.lab.export import export_policy
from mav_master.lab.learner_config import LearnerConfig
from mav_master.lab.learners import LEARNERS, Learner
from mav_master.lab.worlds import WorldDraw
from mav_master.mission.outcome import Outcome
from mav_master.policy.policies import ScriptedPolicy

LOG_COLUMNS = [
    "episode",
    "steps",
    "return",
    "outcome",
    "success",
    "moving_success",
    "epsilon",
    "loss",
    # The episode's drawn world (learner.toml's [randomize]; empty when not drawn).
    *(f.name for f in dataclasses.fields(WorldDraw)),
]
CHECKPOINT = "checkpoint.pt"
DEMO_SEED_OFFSET = 500_000  # demonstration episodes are seeded apart from training ones
EXPLORE_SEED_OFFSET = 250_000  # and each episode's exploration apart from its env
POLICY = "policy.pt"
PARENT_CHECK_S = 1.0  # how often a worker checks that its trainer still runs (wall clock)


def episode_seed(run_seed: int, episode: int) -> int:
    return run_seed * 1_000_003 + episode


def atomic_save(obj: object, path: Path) -> None:
    replace_whole(path, lambda tmp: torch.save(obj, tmp))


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


@dataclass(frozen=True)
class EpisodePlan:
    """One episode to fly: its seeds, its exploration, and the agents to act as."""

    seed: int  # the env's reset seed
    options: dict[str, float] | None
    explore_seed: int  # the exploration's own random stream
    epsilon: float
    guided: float  # an exploring step takes the oracle's action this often (1: a demonstration)
    snapshots: list[dict[str, object]] | None  # each agent's when it starts (None: act live)


@dataclass
class FlownEpisode:
    """What an episode gathered: each step's observation shares, actions and reward."""

    parts: list[list[np.ndarray]]  # one more than the steps: the first observation too
    actions: list[list[int]] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    terminated: bool = False
    outcome: Outcome | None = None
    world: dict[str, float] | None = None  # the drawn world, if drawn


class EpisodeRunner:
    """An env and an acting copy of the learner: flies planned episodes, in this process or
    in a worker's. An episode acts with the network it started with throughout."""

    def __init__(
        self, config: LearnerConfig, learner_name: str, learner: Learner | None = None
    ) -> None:
        torch.set_num_threads(1)
        self.learner = learner or LEARNERS[learner_name](config.ddqn)
        self.env = MasterSlaveCarryEnv(config, action_mode=self.learner.env_action_mode)
        self.oracle = ScriptedPolicy()

    def fly(
        self, plan: EpisodePlan, on_step: Callable[[FlownEpisode], None] | None = None
    ) -> FlownEpisode:
        """The episode ``plan`` describes; ``on_step`` is told of every step as it is flown."""
        learner, env = self.learner, self.env
        if plan.snapshots is not None:
            for agent, snapshot in zip(learner.agents, plan.snapshots, strict=True):
                agent.act_as(snapshot)
        rng = np.random.default_rng(plan.explore_seed)
        obs, info = env.reset(seed=plan.seed, options=plan.options)
        flown = FlownEpisode([learner.split(obs)], world=info["world"])
        done = False
        while not done:
            if rng.random() < plan.epsilon * plan.guided:
                # A guided exploring step: the oracle's action, as each agent's share of it.
                actions = learner.own_actions(self.oracle.act(obs, env.situation()))
            else:
                explore = plan.epsilon * (1.0 - plan.guided)
                parts = flown.parts[-1]
                actions = [
                    a.act(p, explore, rng) for a, p in zip(learner.agents, parts, strict=True)
                ]
            obs, reward, terminated, truncated, info = env.step(learner.join(actions))
            flown.parts.append(learner.split(obs))
            flown.actions.append(actions)
            flown.rewards.append(float(reward))
            done = terminated or truncated
            flown.terminated, flown.outcome = terminated, info.get("outcome")
            if on_step is not None:
                on_step(flown)
        return flown


_worker_runner: EpisodeRunner | None = None  # a worker process's own runner


def _start_worker(config: LearnerConfig, learner_name: str, parent_pid: int) -> None:
    global _worker_runner
    threading.Thread(target=_exit_with, args=(parent_pid,), daemon=True).start()
    _worker_runner = EpisodeRunner(config, learner_name)


def _exit_with(parent_pid: int) -> None:
    """A worker whose trainer was killed exits too, instead of flying on as an orphan."""
    while os.getppid() == parent_pid:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)


def _fly_in_worker(plan: EpisodePlan) -> FlownEpisode:
    return _worker_runner.fly(plan)


class Fleet:
    """Flies a round of planned episodes on ``workers`` processes (1: in this one). Each
    episode depends only on its plan, so a round gives the same episodes on any number.
    With ``live``, episodes act with that learner itself, in this process."""

    def __init__(
        self, config: LearnerConfig, learner_name: str, workers: int, live: Learner | None
    ) -> None:
        self._local = EpisodeRunner(config, learner_name, live) if workers == 1 else None
        self._pool = (
            None
            if workers == 1
            else ProcessPoolExecutor(
                workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_worker,
                initargs=(config, learner_name, os.getpid()),
            )
        )

    def fly(
        self, plans: list[EpisodePlan], on_step: Callable[[FlownEpisode], None] | None = None
    ) -> list[FlownEpisode]:
        if self._pool is None:
            return [self._local.fly(plan, on_step) for plan in plans]
        return list(self._pool.map(_fly_in_worker, plans))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)


def train(
    config: LearnerConfig,
    out_dir: Path,
    episodes: int,
    seed: int,
    learner_name: str = "master",
    resume: bool = False,
    progress: bool = True,
    workers: int = 1,
) -> TrainResult:
    """Train in rounds of ``round_episodes``: each round's episodes are flown with the
    networks as they were at its start (on ``workers`` processes at once), then learnt from
    in episode order. The run is the same for any number of workers. With
    ``per_step_updates``, each episode learns as it goes instead, in this process."""
    per_step = config.ddqn.per_step_updates
    if per_step and workers > 1:
        raise UserError(
            "per_step_updates learns between the steps of an episode, in one process: "
            "train with --workers 1"
        )
    round_episodes = 1 if per_step else config.ddqn.round_episodes
    torch.set_num_threads(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)  # before the networks are built: their first weights come from it
    rng = np.random.default_rng(seed)
    learner = LEARNERS[learner_name](config.ddqn)
    history: list[dict[str, object]] = []
    start = 0
    if resume:
        start, history = _restore(out_dir / CHECKPOINT, learner, rng, seed, learner_name)
    elif (out_dir / CHECKPOINT).exists():
        raise UserError(f"{out_dir} holds a run already: use --resume, or another --out")
    # A round of N episodes keeps at most N workers busy.
    fleet = Fleet(config, learner_name, min(workers, round_episodes), learner if per_step else None)
    try:
        if not resume:
            _demonstrate(fleet, learner, config, seed)
        _rewrite_log(out_dir / "log.csv", history)
        from torch.utils.tensorboard import SummaryWriter  # the heavy import, once it is needed

        writer = SummaryWriter(out_dir / "tensorboard", purge_step=start)
        bar = _progress(progress, start, episodes)
        window = deque(
            (int(h["success"]) for h in history[-config.train.success_window :]),
            maxlen=config.train.success_window,
        )
        try:
            for first in range(start, episodes, round_episodes):
                indices = range(first, min(first + round_episodes, episodes))
                plans = [_plan(learner, config, i, first, seed, per_step) for i in indices]
                stepper = PerStepLearning(learner, config, rng) if per_step else None
                for episode, flown in zip(indices, fleet.fly(plans, stepper), strict=True):
                    row = _learn_from(learner, config, rng, episode, flown, plans[0], stepper)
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
                done = indices[-1] + 1
                every = config.train.checkpoint_every
                if done // every > first // every or done == episodes:
                    _checkpoint(out_dir, learner, rng, done, history, seed, learner_name)
        finally:
            bar.close()
            writer.close()
    finally:
        fleet.close()
    atomic_save(
        {
            "learner": learner_name,
            "frame": config.scenario.frame,
            "agents": [a.policy_state() for a in learner.agents],
        },
        out_dir / POLICY,
    )
    export_policy(out_dir / POLICY)
    plot_returns(history, out_dir / "rewards.png")
    return TrainResult(len(history), history, out_dir)


def _plan(
    learner: Learner, config: LearnerConfig, episode: int, first: int, seed: int, live: bool
) -> EpisodePlan:
    """Training episode ``episode`` of the round from ``first``: seeded by its index,
    explored as the schedule says at the round's start."""
    return EpisodePlan(
        episode_seed(seed, episode),
        curriculum_options(episode, config),
        episode_seed(seed, EXPLORE_SEED_OFFSET + episode),
        epsilon_at(first, config),
        config.ddqn.guided_exploration,
        None if live else [a.snapshot() for a in learner.agents],
    )


class PerStepLearning:
    """``per_step_updates``: each transition is stored, and learnt from, as it is flown."""

    def __init__(self, learner: Learner, config: LearnerConfig, rng: np.random.Generator):
        self.learner, self.config, self.rng = learner, config, rng
        self.owed = 0.0
        self.losses: list[float] = []

    def __call__(self, flown: FlownEpisode) -> None:
        c = self.config.ddqn
        step = len(flown.rewards) - 1
        _record(self.learner, flown, range(step, step + 1), c.mirror_transitions)
        self.owed += c.updates_per_step
        self.losses += _learn(self.learner, self.rng, int(self.owed), c.learning_starts)
        self.owed -= int(self.owed)


def _learn_from(
    learner: Learner,
    config: LearnerConfig,
    rng: np.random.Generator,
    episode: int,
    flown: FlownEpisode,
    plan: EpisodePlan,
    stepper: PerStepLearning | None,
) -> dict[str, object]:
    """Store the episode's transitions, learn from them (§II.A: after the episode, unless
    ``stepper`` did as it flew), and refresh the target networks every
    ``target_update_episodes``; returns its log row."""
    c = config.ddqn
    if stepper is None:
        steps = len(flown.rewards)
        _record(learner, flown, range(steps), c.mirror_transitions)
        losses = _learn(learner, rng, round(steps * c.updates_per_step), c.learning_starts)
    else:
        losses = stepper.losses
    if (episode + 1) % c.target_update_episodes == 0:
        for agent in learner.agents:
            agent.sync_target()
    return {
        "episode": episode + 1,
        "steps": len(flown.rewards),
        "return": round(sum(flown.rewards), 3),
        "outcome": flown.outcome,
        "success": int(flown.outcome == Outcome.GOAL),
        "moving_success": 0.0,
        "epsilon": round(plan.epsilon, 4),
        "loss": round(float(np.mean(losses)), 6) if losses else 0.0,
        **{name: round(value, 4) for name, value in (flown.world or {}).items()},
    }


def _demonstrate(fleet: Fleet, learner: Learner, config: LearnerConfig, seed: int) -> None:
    """Put ``demo_episodes`` of the scripted oracle's flying into every agent's replay buffer."""
    plans = [
        EpisodePlan(
            episode_seed(seed, DEMO_SEED_OFFSET + k),
            None,
            episode_seed(seed, EXPLORE_SEED_OFFSET + DEMO_SEED_OFFSET + k),
            1.0,
            1.0,
            [a.snapshot() for a in learner.agents],
        )
        for k in range(config.ddqn.demo_episodes)
    ]
    for flown in fleet.fly(plans):
        _record(learner, flown, range(len(flown.rewards)), config.ddqn.mirror_transitions)


def _record(learner: Learner, flown: FlownEpisode, steps: range, mirror: bool) -> None:
    """Each agent's transitions of ``steps`` into its replay buffer, and its observations
    into its normaliser, in the order they were flown; with ``mirror``, each followed by its
    mirror image across the pair's heading (the pair, its reward and its physics are
    left-right symmetric, so the mirrored flight is one it could have flown)."""
    last = len(flown.rewards) - 1

    def views(t: int) -> list[list[np.ndarray]]:
        parts = flown.parts[t]
        return [parts, learner.mirror(parts)] if mirror else [parts]

    def actions(t: int) -> list[list[int]]:
        acts = flown.actions[t]
        return [acts, learner.mirror_actions(acts)] if mirror else [acts]

    for i, agent in enumerate(learner.agents):
        if steps.start == 0:
            for parts in views(0):
                agent.norm.update(parts[i])
        for t in steps:
            done = flown.terminated and t == last
            for obs, act, nxt in zip(views(t), actions(t), views(t + 1), strict=True):
                agent.buffer.add(obs[i], act[i], flown.rewards[t], nxt[i], done)
                agent.norm.update(nxt[i])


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
    from mav_common.plot import pyplot

    plt = pyplot()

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
