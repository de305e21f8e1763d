"""Shared fixtures: worlds built from the bundled parameters, flown on simulated time."""

from __future__ import annotations

from pathlib import Path

import pytest
from mav_client import SimLink
from toml_edit import write_toml

from flightsim.config.copter_params import CopterParams, load_parm
from flightsim.config.world_config import WorldConfig, load_world
from flightsim.world import scripted_flights
from flightsim.world.world import World
from mav_master.lab.learner_config import DEFAULT_LEARNER

HOVER_ALT_M = 5.0


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The slow tests first, the longest (``slow(minutes=N)``) foremost, so that two workers
    finish together instead of one starting the longest last."""

    def minutes(item: pytest.Item) -> float:
        slow = item.get_closest_marker("slow")
        return -1.0 if slow is None else slow.kwargs.get("minutes", 0.0)

    items.sort(key=minutes, reverse=True)


@pytest.fixture(autouse=True)
def _clients_end_with_their_test():
    yield
    SimLink.close_all()


@pytest.fixture
def world_config() -> WorldConfig:
    return load_world()


@pytest.fixture
def copter_params() -> CopterParams:
    return load_parm()


@pytest.fixture
def pair(world_config: WorldConfig, copter_params: CopterParams) -> World:
    """Both drones on the ground with the object between them."""
    world = World(world_config, copter_params)
    yield world
    world.close()


@pytest.fixture
def airborne_pair(pair: World) -> World:
    """Both drones hovering at HOVER_ALT_M, carrying the object."""
    scripted_flights.take_off(pair, HOVER_ALT_M)
    pair.run(5.0)
    return pair


# The learner's parameters cut down to a few short episodes, for runs that only must work.
TINY = {
    "scenario": {"start": "airborne", "max_steps": 12},
    "paper_scenario": {"start": "airborne"},
    "ddqn": {
        "learning_starts": 20,
        "demo_episodes": 1,
        "epsilon_decay_episodes": 4,
        "round_episodes": 2,  # rounds for two workers to share
    },
    "train": {"checkpoint_every": 2, "episodes": 3, "eval_episodes": 2},
}


@pytest.fixture
def tiny_config(tmp_path) -> Path:
    return write_toml(tmp_path / "tiny.toml", TINY, DEFAULT_LEARNER)
