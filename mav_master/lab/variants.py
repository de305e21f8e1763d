"""The variants ``mav-master compare`` trains (``VARIANTS``), and the pairs of them it sets
against each other seed by seed (``CONTRASTS``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from mav_master.lab.learner_config import LearnerConfig


def _same(config: LearnerConfig) -> LearnerConfig:
    return config


def _no_oracle(config: LearnerConfig) -> LearnerConfig:
    ddqn = dataclasses.replace(config.ddqn, demo_episodes=0, guided_exploration=0.0)
    return dataclasses.replace(config, ddqn=ddqn)


def _home_frame(config: LearnerConfig) -> LearnerConfig:
    return dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, frame="home"))


@dataclass(frozen=True)
class Variant:
    name: str
    learner: str  # a key of mav_master.lab.learners.LEARNERS, or the SB3 baseline's
    what: str
    configure: Callable[[LearnerConfig], LearnerConfig] = _same


VARIANTS = {
    v.name: v
    for v in (
        Variant("master", "master", "the paper's master-slave DDQN, the defaults"),
        Variant(
            "master-plain",
            "master",
            "the same with no oracle: no demonstrations, plain epsilon-greedy",
            _no_oracle,
        ),
        Variant("independent-own", "independent", "two DDQN agents, each its own 7-D state"),
        Variant(
            "independent-shared",
            "independent-shared",
            "two DDQN agents, each the whole 14-D state, each its own wheel",
        ),
        Variant(
            "independent-own-plain",
            "independent",
            "independent-own with no oracle: the paper's foil as the paper would train it",
            _no_oracle,
        ),
        Variant(
            "independent-shared-plain",
            "independent-shared",
            "independent-shared with no oracle: the architecture alone, without the oracle",
            _no_oracle,
        ),
        Variant(
            "master-home-frame",
            "master",
            "the master, state in the paper's home frame",
            _home_frame,
        ),
        Variant("sb3-dqn", "sb3-dqn", "Stable-Baselines3's DQN on the master's observation"),
    )
}


@dataclass(frozen=True)
class Contrast:
    """Two variants set against each other seed by seed: both trained on the same training
    seed and evaluated on the same held-out episodes, so each seed gives one difference."""

    first: str
    second: str
    what: str


CONTRASTS = (
    Contrast("master", "independent-own", "the paper's comparison: each agent its own drone"),
    Contrast("master", "independent-shared", "the architecture alone: the same 14-D state"),
    Contrast("independent-shared", "independent-own", "the information alone: 14-D against 7-D"),
    Contrast("master", "master-plain", "what the oracle's help adds"),
    Contrast("master-plain", "independent-shared-plain", "the architecture alone, with no oracle"),
    Contrast("master-plain", "independent-own-plain", "the paper's comparison, with no oracle"),
    Contrast("master", "master-home-frame", "the goal-heading frame against the home frame"),
    Contrast("master", "sb3-dqn", "this DDQN with its oracle against Stable-Baselines3's DQN"),
    Contrast("master-plain", "sb3-dqn", "this DDQN against Stable-Baselines3's DQN, no oracle"),
)


def guided_episodes(variant: Variant, config: LearnerConfig) -> int:
    """The training episodes of exploration's decay, for a variant whose exploration the
    oracle guides (none otherwise): while exploration is high, the moving success is more the
    oracle's than the learner's, so episodes to 80 % is counted only after them. (At the
    exploration's end the oracle still picks ``epsilon_end`` × ``guided_exploration`` of the
    steps.)"""
    ddqn = variant.configure(config).ddqn
    if variant.learner == "sb3-dqn" or ddqn.guided_exploration <= 0:
        return 0
    return ddqn.epsilon_decay_episodes
