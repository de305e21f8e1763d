"""Rough air (params/rough_air.toml): the drawn worlds, and the real GPS glitches made in some
of them, that the master's checks are held to: no false alarm, each glitch named."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mav_common.config import PARAMS_DIR, load_toml, require
from mav_master.lab.env import GpsGlitch
from mav_master.lab.evaluate import EpisodeResult, run_episodes
from mav_master.lab.learner_config import LearnerConfig, RandomizeConfig
from mav_master.policy.policies import Policy

DEFAULT_ROUGH_AIR = PARAMS_DIR / "rough_air.toml"
SYSIDS = (1, 2)


@dataclass(frozen=True)
class GlitchDraw:
    """The glitches made: on a drone drawn at random, ``after_s`` into the flight, ``size_m``
    off toward a bearing drawn at random (each a [low, high] range)."""

    after_s: tuple[float, float]
    size_m: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ("after_s", "size_m"):
            low, high = getattr(self, name)
            require(0.0 <= low <= high, f"glitch.{name} is [low, high], 0 <= low <= high")


@dataclass(frozen=True)
class RoughAirConfig:
    randomize: RandomizeConfig
    glitch: GlitchDraw


def load_rough_air(path: Path = DEFAULT_ROUGH_AIR) -> RoughAirConfig:
    return load_toml(RoughAirConfig, Path(path))


def glitch_plan(
    seeds: list[int], glitched: int, config: GlitchDraw, seed: int
) -> dict[int, GpsGlitch]:
    """A glitch for ``glitched`` of ``seeds``, those and each glitch drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(seeds), size=min(glitched, len(seeds)), replace=False)
    plan = {}
    for k in sorted(chosen):
        size, bearing = rng.uniform(*config.size_m), rng.uniform(0.0, 2.0 * math.pi)
        plan[seeds[k]] = GpsGlitch(
            int(rng.choice(SYSIDS)),
            float(rng.uniform(*config.after_s)),
            float(size * math.cos(bearing)),
            float(size * math.sin(bearing)),
        )
    return plan


def fly(
    policy: Policy,
    seeds: list[int],
    learner: LearnerConfig,
    config: RoughAirConfig,
    glitches: dict[int, GpsGlitch] | None = None,
    progress: bool = False,
) -> list[EpisodeResult]:
    """``policy`` over ``seeds``, each in its drawn rough air, with ``glitches`` made."""
    rough = dataclasses.replace(learner, randomize=config.randomize)
    return run_episodes(policy, seeds, rough, progress=progress, glitches=glitches)
