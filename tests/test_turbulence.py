"""MIL-F-8785C's low-altitude gusts: their intensity from W20, their time scale from the
height and airspeed, and one field for both drones."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flightsim.world import scripted_flights
from flightsim.world.turbulence import GUST_RATE_HZ, Turbulence, intensities_mps
from flightsim.world.world import World

HEIGHT_M = 5.0


def _series(airspeed_mps: float, seconds: float, seed: int = 1) -> np.ndarray:
    field = Turbulence(np.random.default_rng(seed))
    out = []
    for _ in range(int(seconds * GUST_RATE_HZ)):
        field.step(1.0 / GUST_RATE_HZ, HEIGHT_M, airspeed_mps)
        out.append(list(field.unit_uvw))
    return np.array(out)


def test_the_intensities_are_the_standards_low_altitude_ones() -> None:
    """sigma_w = 0.1 W20; at 5 m (16.4 ft) sigma_u = sigma_w / 0.1905^0.4 = 1.94 sigma_w."""
    sigma_u, sigma_w = intensities_mps(23.1, HEIGHT_M)
    assert sigma_w == pytest.approx(2.31)
    assert sigma_u / sigma_w == pytest.approx((0.177 + 0.000823 * HEIGHT_M / 0.3048) ** -0.4)
    assert intensities_mps(0.0, HEIGHT_M) == (0.0, 0.0)
    # Clipped at 10 ft on the ground, and held at 1,000 ft above it.
    assert intensities_mps(10.0, 0.0) == intensities_mps(10.0, 3.048)
    assert intensities_mps(10.0, 500.0) == intensities_mps(10.0, 304.8)


def test_the_unit_field_has_unit_variance_and_decorrelates_over_its_scale_length() -> None:
    uvw = _series(airspeed_mps=10.0, seconds=600.0)
    assert uvw.std(axis=0) == pytest.approx([1.0, 1.0, 1.0], abs=0.12)
    # w's time constant at 5 m and 10 m/s: L_w / 2V = 1.524 m / 20 m/s = 76 ms; u's is
    # L_u / V = 36 m / 10 m/s = 3.6 s. A second apart, w has forgotten, u has not.
    lag = GUST_RATE_HZ
    corr = [np.corrcoef(uvw[:-lag, k], uvw[lag:, k])[0, 1] for k in range(3)]
    assert corr[0] > 0.6 and abs(corr[2]) < 0.15


def test_a_faster_pair_meets_faster_gusts() -> None:
    lag = GUST_RATE_HZ // 2
    slow, fast = _series(2.0, 300.0), _series(15.0, 300.0)
    c_slow = np.corrcoef(slow[:-lag, 0], slow[lag:, 0])[0, 1]
    c_fast = np.corrcoef(fast[:-lag, 0], fast[lag:, 0])[0, 1]
    assert c_fast < c_slow - 0.1


def test_the_gust_lies_along_the_wind() -> None:
    field = Turbulence(np.random.default_rng(3))
    field.step(0.01, HEIGHT_M, 5.0)  # at 5 m
    field.unit_uvw = [1.0, 0.0, 0.0]
    sigma_u, _ = intensities_mps(10.0, HEIGHT_M)
    gn, ge, gd = field.gust_ned_mps(10.0, (0.0, 5.0))  # a wind toward the east
    assert (gn, ge, gd) == pytest.approx((0.0, sigma_u, 0.0))
    assert field.gust_ned_mps(10.0, (0.0, 0.0))[0] == pytest.approx(sigma_u)


def _turbulent(world_config, w20_mps: float):
    wind = dataclasses.replace(
        world_config.wind, velocity_ne_mps=(0.0, 5.0), turbulence_w20_mps=w20_mps
    )
    return dataclasses.replace(world_config, wind=wind)


@pytest.mark.parametrize("w20_mps", [0.5, 15.4])
def test_both_drones_meet_one_gust_whose_strength_follows_w20(
    world_config, copter_params, w20_mps
) -> None:
    """Moderate turbulence (W20 15.4 m/s) at the hover: the drones, 2 m apart, meet the same
    air, and it gusts as the standard has it; at W20 0.5 m/s it hardly gusts at all."""
    world = World(_turbulent(world_config, w20_mps), copter_params, seed=6)
    scripted_flights.take_off(world, HEIGHT_M)
    air = []
    for _ in range(300):
        world.run(0.1)
        air.append([v.airframe.air_velocity_ned_mps() for v in world.vehicles])
    air = np.array(air)  # step, drone, NED
    assert np.abs(air[:, 0] - air[:, 1]).max() < 0.05 * max(w20_mps, 1.0)
    sigma_u, sigma_w = intensities_mps(w20_mps, HEIGHT_M)
    spread = air[:, 0].std(axis=0)
    assert spread[2] == pytest.approx(sigma_w, rel=0.4)
    assert math.hypot(spread[0], spread[1]) < 2.0 * sigma_u
