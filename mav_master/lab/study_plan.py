"""The convergence study's plan (``params/study.toml``): which learners, seeds and budget it
trains, and the rule that decides each contrast. Written before the study's first run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mav_common.config import PARAMS_DIR, load_toml, require
from mav_master.lab.variants import CONTRASTS, VARIANTS, Contrast

DEFAULT_PLAN = PARAMS_DIR / "study.toml"


@dataclass(frozen=True)
class StudyConfig:
    learners: tuple[str, ...]
    first_seed: int
    seeds: int
    episodes: int
    eval_episodes: int
    success_target: float
    equivalence_episodes: float
    equivalence_success: float
    bootstrap_resamples: int
    bootstrap_seed: int

    def __post_init__(self) -> None:
        unknown = [name for name in self.learners if name not in VARIANTS]
        require(not unknown, f"study.learners: unknown variants {', '.join(unknown)}")
        require(len(set(self.learners)) == len(self.learners), "study.learners are distinct")
        require(self.seeds >= 2, "study.seeds must be at least 2: a contrast's interval needs 2")
        require(self.first_seed >= 0, "study.first_seed must not be negative")
        require(self.episodes >= 1 and self.eval_episodes >= 1, "study.*episodes are positive")
        require(0.0 < self.success_target <= 1.0, "study.success_target lies within (0, 1]")
        require(self.bootstrap_resamples >= 100, "study.bootstrap_resamples must be 100 or more")

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.seeds))

    @property
    def contrasts(self) -> list[Contrast]:
        """compare's contrasts between the study's learners."""
        return [c for c in CONTRASTS if c.first in self.learners and c.second in self.learners]


@dataclass(frozen=True)
class StudyPlan:
    study: StudyConfig


def load_plan(path: Path = DEFAULT_PLAN) -> StudyConfig:
    return load_toml(StudyPlan, Path(path)).study
