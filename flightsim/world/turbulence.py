"""The turbulence the pair flies through: MIL-F-8785C's Dryden gusts at low altitude, one
field for both drones and the object.

The model is MIL-F-8785C's below 1,000 ft, at the pair's height above the ground h (in feet,
at least 10):

- scale lengths L_w = h and L_u = L_v = h / (0.177 + 0.000823 h)^1.2;
- intensities sigma_w = 0.1 W20 and sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
  W20 the wind speed at 20 ft (7.7 m/s light, 15.4 moderate, 23.1 severe);
- each component a first-order Gauss-Markov process, as in MIL-HDBK-1797's discrete Dryden
  form: u with the time constant L_u / V, v with L_u / 2V and w with L_w / 2V, V the pair's
  airspeed (at least ``LEAST_AIRSPEED_MPS``); u along the steady wind, v across it, w down.

JSBSim's own Milspec model is not used: it evaluates the standard at the altitude above sea
level, so at a home some hundreds of metres up it runs the medium-altitude blend, where the
probability-of-exceedance index sets the gusts and W20 hardly counts. And each drone's JSBSim
would draw gusts of its own, while two drones 2 m apart meet the same air: the pair's width is
well under L_u (36 m at 5 m up), though near L_w there, so the vertical gusts of the two
would in truth differ somewhat.

A drone's own W20 (SIM_WIND_TURB) scales the one field for it: the same gust shape, its own
intensity.
"""

from __future__ import annotations

import math

import numpy as np

from flightsim.physics.airframe import FT_M

LEAST_HEIGHT_FT = 10.0  # MIL-F-8785C's scale lengths are clipped here near the ground
LOW_ALTITUDE_FT = 1000.0  # the low-altitude model's ceiling: above it, its values there
LEAST_AIRSPEED_MPS = 1.0  # gusts keep changing over a pair hovering in still air
GUST_RATE_HZ = 100  # the gusts are drawn this often: their shortest time constant near the
# ground, L_w / 2V, is 76 ms at 20 m/s
DRAWS_AT_ONCE = 1024  # normal numbers drawn per call to the generator


def _shape(height_m: float) -> tuple[float, float, float]:
    """L_u and L_w (m) and sigma_u / sigma_w at ``height_m`` above the ground."""
    h_ft = min(max(height_m / FT_M, LEAST_HEIGHT_FT), LOW_ALTITUDE_FT)
    k = 0.177 + 0.000823 * h_ft
    return h_ft / k**1.2 * FT_M, h_ft * FT_M, 1.0 / k**0.4


def intensities_mps(w20_mps: float, height_m: float) -> tuple[float, float]:
    """sigma_u (= sigma_v) and sigma_w at ``height_m`` above the ground, in W20 ``w20_mps``."""
    return _sigmas(w20_mps, _shape(height_m)[2])


def _sigmas(w20_mps: float, ratio: float) -> tuple[float, float]:
    sigma_w = 0.1 * w20_mps
    return sigma_w * ratio, sigma_w


class Turbulence:
    """The unit gust field (each component of variance 1), stepped at GUST_RATE_HZ."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.unit_uvw = [0.0, 0.0, 0.0]
        self._draws: list[list[float]] = []
        self._next = 0
        self._ratio = 1.0  # sigma_u / sigma_w at the last step's height

    def step(self, dt_s: float, height_m: float, airspeed_mps: float) -> None:
        """Advance the field by ``dt_s`` at the pair's ``height_m`` and ``airspeed_mps``."""
        if self._next == len(self._draws):
            self._draws = self.rng.standard_normal((DRAWS_AT_ONCE, 3)).tolist()
            self._next = 0
        nu = self._draws[self._next]
        self._next += 1
        length_u_m, length_w_m, self._ratio = _shape(height_m)
        v = max(airspeed_mps, LEAST_AIRSPEED_MPS)
        uvw = self.unit_uvw
        for axis, tau_s in enumerate(
            (length_u_m / v, length_u_m / (2.0 * v), length_w_m / (2.0 * v))
        ):
            a = math.exp(-dt_s / tau_s)
            uvw[axis] = a * uvw[axis] + math.sqrt(1.0 - a * a) * nu[axis]

    def gust_ned_mps(
        self, w20_mps: float, wind_ne_mps: tuple[float, float]
    ) -> tuple[float, float, float]:
        """The gust, NED, at the last step's height, for a drone in W20 ``w20_mps`` and the
        steady ``wind_ne_mps`` (its u axis; north in still air)."""
        sigma_u, sigma_w = _sigmas(w20_mps, self._ratio)
        uvw = self.unit_uvw
        u, v, w = sigma_u * uvw[0], sigma_u * uvw[1], sigma_w * uvw[2]
        speed = math.hypot(*wind_ne_mps)
        cos_psi, sin_psi = (
            (wind_ne_mps[0] / speed, wind_ne_mps[1] / speed) if speed > 0.0 else (1.0, 0.0)
        )
        return cos_psi * u - sin_psi * v, sin_psi * u + cos_psi * v, w
