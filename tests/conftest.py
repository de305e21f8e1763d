"""Shared fixtures: worlds built from the bundled parameters, flown on simulated time."""

from __future__ import annotations

import pytest

from flightsim import pattern
from flightsim.copter_params import CopterParams, load_parm
from flightsim.world import World
from flightsim.world_config import WorldConfig, load_world

HOVER_ALT_M = 5.0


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
    pattern.take_off(pair, HOVER_ALT_M)
    pair.run(5.0)
    return pair
