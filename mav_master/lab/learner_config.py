"""The learner's configuration (``params/learner.toml``), checked on load."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from mav_common.config import PARAMS_DIR, load_toml, require
from mav_master.config import FRAMES

DEFAULT_LEARNER = PARAMS_DIR / "learner.toml"
LEARNER_NAMES = ("master", "independent", "independent-shared")  # see mav_master/lab/learners.py
SCENARIO_NAMES = ("wide", "paper")  # learner.toml's [scenario] and [paper_scenario]


@dataclass(frozen=True)
class ScenarioConfig:
    start: str
    goal_distance_min_m: float
    goal_distance_max_m: float
    goal_bearing_max_deg: float
    start_heading_max_deg: float
    area_radius_m: float
    max_steps: int
    frame: str

    def __post_init__(self) -> None:
        require(self.start in ("ground", "airborne"), "scenario.start is 'ground' or 'airborne'")
        require(self.frame in FRAMES, f"scenario.frame is one of {', '.join(FRAMES)}")
        require(
            self.goal_distance_max_m < self.area_radius_m,
            "scenario.area_radius_m must be beyond goal_distance_max_m",
        )
        require(
            0 < self.goal_distance_min_m <= self.goal_distance_max_m,
            "scenario.goal_distance_min_m must be positive and at most goal_distance_max_m",
        )


@dataclass(frozen=True)
class RewardConfig:
    mode: str
    goal_reward: float
    band_d_max_m: tuple[float, ...]
    band_growth: tuple[float, ...]
    band_base: tuple[float, ...]
    band_total: tuple[float, ...]
    beyond_per_m: float
    closer_twice: float
    farther_twice: float
    collision: float

    def __post_init__(self) -> None:
        require(self.mode in ("table", "formula"), "reward.mode is 'table' or 'formula'")
        n = len(self.band_d_max_m)
        require(
            len(self.band_growth) == len(self.band_base) == len(self.band_total) == n,
            "reward.band_* lists must be of one length",
        )
        require(list(self.band_d_max_m) == sorted(self.band_d_max_m), "reward.band_d_max_m rises")


@dataclass(frozen=True)
class DdqnConfig:
    hidden: int
    learning_rate: float
    gamma: float
    batch_size: int
    buffer_size: int
    learning_starts: int
    demo_episodes: int
    epsilon_start: float
    guided_exploration: float
    epsilon_end: float
    epsilon_decay_episodes: int
    target_update_episodes: int
    round_episodes: int
    updates_per_step: float
    per_step_updates: bool
    huber_delta: float
    max_grad_norm: float
    reward_scale: float
    mirror_transitions: bool

    def __post_init__(self) -> None:
        require(self.round_episodes >= 1, "ddqn.round_episodes must be at least 1")
        require(self.target_update_episodes >= 1, "ddqn.target_update_episodes must be at least 1")


@dataclass(frozen=True)
class Sb3Config:
    """Stable-Baselines3's DQN, the baseline of ``compare`` (mav_master/lab/sb3_baseline.py)."""

    hidden: int
    learning_rate: float
    gamma: float
    batch_size: int
    buffer_size: int
    learning_starts: int
    train_freq: int
    gradient_steps: int
    target_update_interval: int
    exploration_decay_steps: int
    exploration_final_eps: float
    max_grad_norm: float
    reward_scale: float


@dataclass(frozen=True)
class TrainConfig:
    episodes: int
    curriculum_episodes: int
    checkpoint_every: int
    eval_episodes: int
    success_window: int

    def __post_init__(self) -> None:
        require(self.curriculum_episodes >= 0, "train.curriculum_episodes must not be negative")


@dataclass(frozen=True)
class RandomizeConfig:
    """Each episode's world drawn from its seed, uniformly within each range, in place of
    world.toml's own value of the key named (mav_master/lab/worlds.py)."""

    enabled: bool
    wind_speed_mps: tuple[float, float]  # [wind] velocity_ne_mps: this fast, from any bearing
    turbulence_w20_mps: tuple[float, float]  # [wind] turbulence_w20_mps
    mass_kg: tuple[float, float]  # [payload] mass_kg
    tether_length_scale: tuple[float, float]  # [payload] tether_length_m, times this
    gps_noise_scale: tuple[float, float]  # [gps] pos_noise_m, alt_noise_m, vel_noise_mps, times

    def __post_init__(self) -> None:
        for name in ("wind_speed_mps", "turbulence_w20_mps", "mass_kg"):
            low, high = getattr(self, name)
            require(0.0 <= low <= high, f"randomize.{name} is [low, high], 0 <= low <= high")
        for name in ("tether_length_scale", "gps_noise_scale"):
            low, high = getattr(self, name)
            require(0.0 < low <= high, f"randomize.{name} is [low, high], 0 < low <= high")


@dataclass(frozen=True)
class LearnerConfig:
    scenario: ScenarioConfig
    paper_scenario: ScenarioConfig
    randomize: RandomizeConfig
    reward: RewardConfig
    ddqn: DdqnConfig
    sb3: Sb3Config
    train: TrainConfig

    def with_scenario(self, name: str) -> LearnerConfig:
        """This config flying scenario ``name`` (one of SCENARIO_NAMES) as its ``scenario``;
        the paper's flies world.toml's world, never a drawn one."""
        if name == "paper":
            randomize = dataclasses.replace(self.randomize, enabled=False)
            return dataclasses.replace(self, scenario=self.paper_scenario, randomize=randomize)
        return self

    def randomized(self, enabled: bool = True) -> LearnerConfig:
        """This config with each episode's world drawn (or not)."""
        return dataclasses.replace(
            self, randomize=dataclasses.replace(self.randomize, enabled=enabled)
        )


def load_learner(path: Path = DEFAULT_LEARNER) -> LearnerConfig:
    return load_toml(LearnerConfig, Path(path))
