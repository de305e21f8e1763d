"""Varied worlds: each episode's wind, object and GPS drawn from its seed (learner.toml's
``[randomize]``), as training and ``eval --randomize`` fly them."""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flightsim.config.world_config import WorldConfig
from mav_master.lab.learner_config import RandomizeConfig

MASS_BANDS_KG = (0.2, 0.4, 0.6, 0.8)  # the tables' object-mass bands: 0.2-0.4, 0.4-0.6, 0.6-0.8


@dataclass(frozen=True)
class WorldDraw:
    """One episode's drawn world, as its log records it."""

    wind_speed_mps: float
    wind_from_deg: float  # where the wind blows from, clockwise from north (a weather report's)
    turbulence_w20_mps: float
    mass_kg: float
    tether_length_m: float
    gps_noise_scale: float

    @property
    def wind_ne_mps(self) -> tuple[float, float]:
        """The air's velocity, north and east: toward where the wind blows."""
        towards = math.radians(self.wind_from_deg + 180.0)
        return self.wind_speed_mps * math.cos(towards), self.wind_speed_mps * math.sin(towards)


def draw(config: RandomizeConfig, base: WorldConfig, rng: np.random.Generator) -> WorldDraw:
    """A world around ``base``, drawn with ``rng`` within ``config``'s ranges."""
    scale = rng.uniform(*config.tether_length_scale)
    return WorldDraw(
        wind_speed_mps=float(rng.uniform(*config.wind_speed_mps)),
        wind_from_deg=float(rng.uniform(0.0, 360.0)),
        turbulence_w20_mps=float(rng.uniform(*config.turbulence_w20_mps)),
        mass_kg=float(rng.uniform(*config.mass_kg)),
        tether_length_m=float(base.payload.tether_length_m * scale),
        gps_noise_scale=float(rng.uniform(*config.gps_noise_scale)),
    )


def apply(world: WorldDraw, base: WorldConfig) -> WorldConfig:
    """``base`` with ``world``'s values in place of its own."""
    wind = dataclasses.replace(
        base.wind,
        velocity_ne_mps=world.wind_ne_mps,
        turbulence_w20_mps=world.turbulence_w20_mps,
    )
    payload = dataclasses.replace(
        base.payload, mass_kg=world.mass_kg, tether_length_m=world.tether_length_m
    )
    k = world.gps_noise_scale
    gps = dataclasses.replace(
        base.gps,
        pos_noise_m=base.gps.pos_noise_m * k,
        alt_noise_m=base.gps.alt_noise_m * k,
        vel_noise_mps=base.gps.vel_noise_mps * k,
    )
    return dataclasses.replace(base, wind=wind, payload=payload, gps=gps)


def wind_band(speed_mps: float) -> str:
    """The tables' wind-speed band: 0-2, 2-5 or 5-8 m/s (and beyond)."""
    if speed_mps < 2.0:
        return "0-2 m/s"
    if speed_mps < 5.0:
        return "2-5 m/s"
    return "5-8 m/s" if speed_mps <= 8.0 else "over 8 m/s"


def wind_relative(world: WorldDraw, goal_bearing_deg: float) -> str:
    """Where the wind blows from, seen from the pair flying from home to the goal: against
    it (head, within 45° of the goal's bearing), behind it (tail) or across it (cross)."""
    off_deg = abs((world.wind_from_deg - goal_bearing_deg + 180.0) % 360.0 - 180.0)
    if off_deg <= 45.0:
        return "head"
    return "tail" if off_deg >= 135.0 else "cross"


def mass_band(mass_kg: float) -> str:
    """The tables' object-mass band (the outer bands take what lies beyond them)."""
    edges = MASS_BANDS_KG
    i = min(max(bisect.bisect_right(edges, mass_kg), 1), len(edges) - 1)
    return f"{edges[i - 1]:g}-{edges[i]:g} kg"
