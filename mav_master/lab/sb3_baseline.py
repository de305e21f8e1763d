"""A reviewer's first baseline: Stable-Baselines3's DQN on ``MasterSlaveCarry-v0``.

It sees the master's 14-D observation (whitened by SB3's own ``VecNormalize``), picks the
pair's action, and trains for the same number of episodes as this project's learners, on the
same training episodes (each reset seeded by the run's seed and the episode's index, as
``train`` seeds them). Its settings are learner.toml's ``[sb3]``. SB3's DQN is the plain DQN
of Mnih et al., not a Double DQN, with no demonstrations and no guided exploration.

A run checkpoints every ``checkpoint_every`` episodes (the model, its replay buffer, the
normaliser and the history) and resumes from the last one; the exploration's random stream
starts anew on a resume, so a resumed run is a valid run but not the same one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from mav_common.atomic import replace_whole
from mav_common.errors import UserError
from mav_master.lab.env import MasterSlaveCarryEnv
from mav_master.lab.learner_config import LearnerConfig
from mav_master.lab.train import TrainResult, episode_seed
from mav_master.mission.outcome import Outcome
from mav_master.policy.actions import Action
from mav_master.policy.policies import Situation

LEARNER = "sb3-dqn"
MODEL, BUFFER, NORMALISER, HISTORY = "sb3_model.zip", "sb3_buffer.pkl", "sb3_norm.pkl", "sb3.json"


class SeededEpisodes(gymnasium.Wrapper):
    """Seeds episode k of a run as ``train`` does, and logs each episode as ``train`` logs
    it (the return in Table I's units, before the learner's reward scale)."""

    def __init__(self, env: MasterSlaveCarryEnv, run_seed: int, history: list[dict]) -> None:
        super().__init__(env)
        self.run_seed, self.history = run_seed, history
        self._return, self._steps = 0.0, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        self._return, self._steps = 0.0, 0
        return self.env.reset(seed=episode_seed(self.run_seed, len(self.history)), options=options)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        self._steps += 1
        if terminated or truncated:
            self.history.append(
                {
                    "episode": len(self.history) + 1,
                    "steps": self._steps,
                    "return": round(self._return, 3),
                    "outcome": info.get("outcome"),
                    "success": int(info.get("outcome") == Outcome.GOAL),
                }
            )
        return obs, reward, terminated, truncated, info


def _envs(config: LearnerConfig, seed: int, history: list[dict]) -> Any:
    from stable_baselines3.common.vec_env import DummyVecEnv

    scale = config.sb3.reward_scale

    def make() -> gymnasium.Env:
        env = SeededEpisodes(MasterSlaveCarryEnv(config), seed, history)
        return gymnasium.wrappers.TransformReward(env, lambda r: r * scale)

    return DummyVecEnv([make])


def train_sb3(
    config: LearnerConfig, out_dir: Path, episodes: int, seed: int, resume: bool = False
) -> TrainResult:
    """``episodes`` of SB3 DQN into ``out_dir`` (``resume``: from its checkpoint)."""
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    c = config.sb3
    history: list[dict] = []
    bound_steps = episodes * config.scenario.max_steps  # no run can take more
    if resume:
        if not (out_dir / HISTORY).exists():
            raise UserError(f"nothing to resume: {out_dir / HISTORY} does not exist")
        history += json.loads((out_dir / HISTORY).read_text())["history"]
        envs = VecNormalize.load(str(out_dir / NORMALISER), _envs(config, seed, history))
        model = DQN.load(out_dir / MODEL, env=envs, device="cpu")
        model.load_replay_buffer(out_dir / BUFFER)
    else:
        if (out_dir / HISTORY).exists():
            raise UserError(f"{out_dir} holds a run already: resume it, or use another folder")
        envs = VecNormalize(_envs(config, seed, history), norm_obs=True, norm_reward=False)
        model = DQN(
            "MlpPolicy",
            envs,
            learning_rate=c.learning_rate,
            buffer_size=c.buffer_size,
            learning_starts=c.learning_starts,
            batch_size=c.batch_size,
            gamma=c.gamma,
            train_freq=c.train_freq,
            gradient_steps=c.gradient_steps,
            target_update_interval=c.target_update_interval,
            exploration_fraction=min(c.exploration_decay_steps / bound_steps, 1.0),
            exploration_final_eps=c.exploration_final_eps,
            max_grad_norm=c.max_grad_norm,
            policy_kwargs={"net_arch": [c.hidden, c.hidden]},
            seed=seed,
            device="cpu",
        )
    model.set_logger(Logger(None, []))  # no SB3 log: its default is a folder in /tmp a run
    every = config.train.checkpoint_every

    def checkpoint() -> None:
        # Each file replaced whole (its temporary keeps its extension, which SB3 insists on);
        # the history last, so that it never claims more than is saved.
        saves = (
            (MODEL, model.save),
            (BUFFER, model.save_replay_buffer),
            (NORMALISER, lambda path: envs.save(str(path))),
            (HISTORY, lambda path: path.write_text(json.dumps({"seed": seed, "history": history}))),
        )
        for name, save in saves:
            replace_whole(out_dir / name, save)

    class Budget(BaseCallback):
        """Stops at ``episodes`` and checkpoints every ``checkpoint_every``."""

        def _on_step(self) -> bool:
            if any(self.locals["dones"]) and len(history) % every == 0:
                checkpoint()
            return len(history) < episodes

    if len(history) < episodes:
        model.learn(
            bound_steps - model.num_timesteps, callback=Budget(), reset_num_timesteps=not resume
        )
    checkpoint()
    _moving_success(history, config.train.success_window)
    return TrainResult(len(history), history, out_dir)


def _moving_success(history: list[dict], window: int) -> None:
    successes = [h["success"] for h in history]
    for i, row in enumerate(history):
        recent = successes[max(0, i + 1 - window) : i + 1]
        row["moving_success"] = sum(recent) / len(recent)


class Sb3Policy:
    """A trained SB3 run, acting greedily on the master's observation."""

    action_mode = "master"

    def __init__(self, run_dir: Path, config: LearnerConfig) -> None:
        from stable_baselines3 import DQN
        from stable_baselines3.common.vec_env import VecNormalize

        if not (run_dir / MODEL).is_file():
            raise UserError(f"no SB3 model in {run_dir}")
        self.norm = VecNormalize.load(str(run_dir / NORMALISER), _envs(config, 0, []))
        self.norm.training = False
        self.model = DQN.load(run_dir / MODEL, device="cpu")
        self.name = f"{LEARNER}:{run_dir}"

    def act(self, observation: np.ndarray, situation: Situation) -> Action:
        action, _ = self.model.predict(self.norm.normalize_obs(observation), deterministic=True)
        return Action(int(action))
