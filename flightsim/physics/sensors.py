"""Seeded sensor models: GPS, IMU (accelerometer and gyro) and the autopilot's attitude estimate.

Noise comes from one numpy Generator per vehicle, drawn in blocks so that each sample costs a
list lookup; the same seed gives the same samples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from flightsim.config.world_config import AhrsConfig, GpsConfig, ImuConfig
from flightsim.physics.airframe import AirframeState
from mav_common.geo import GeoOrigin
from mav_common.protocol import GPS_FIX_3D, GPS_FIX_NONE


class GaussianBlocks:
    """Standard-normal rows of a fixed width, drawn from ``rng`` a block at a time:
    ``row()`` gives the next one."""

    def __init__(self, rng: np.random.Generator, width: int, block_rows: int = 512) -> None:
        self._rng = rng
        self._width = width
        self._block_rows = block_rows
        self._block: list[list[float]] = []
        self._next = 0

    def row(self) -> list[float]:
        if self._next == len(self._block):
            self._block = self._rng.standard_normal((self._block_rows, self._width)).tolist()
            self._next = 0
        self._next += 1
        return self._block[self._next - 1]


class GpsSample(NamedTuple):
    time_s: float
    fix_type: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    vel_ned_mps: tuple[float, float, float]
    satellites: int
    hdop: float


class ImuSample(NamedTuple):
    time_s: float
    accel_frd_mps2: tuple[float, float, float]
    gyro_frd_rps: tuple[float, float, float]


class AttitudeSample(NamedTuple):
    time_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_frd_rps: tuple[float, float, float]


class Gps:
    def __init__(self, config: GpsConfig, origin: GeoOrigin, rng: np.random.Generator) -> None:
        self.config = config
        self.origin = origin
        self._noise = GaussianBlocks(rng, 6)
        self.enabled = True  # SIM_GPS1_ENABLE: off, the receiver reports no fix
        self.glitch = (0.0, 0.0, 0.0)  # SIM_GPS1_GLTCH_*: latitude, longitude (deg), altitude (m)

    def sample(self, time_s: float, truth: AirframeState) -> GpsSample:
        c = self.config
        z = self._noise.row()
        if time_s < c.fix_delay_s:
            return GpsSample(time_s, GPS_FIX_NONE, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), 0, 99.99)
        if not self.enabled:  # as ArduPilot SITL's disabled GPS: no fix, 3 satellites
            return GpsSample(time_s, GPS_FIX_NONE, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), 3, 99.99)
        n, e, d = truth.pos_ned_m
        lat, lon, alt = self.origin.to_geodetic(
            n + c.pos_noise_m * z[0], e + c.pos_noise_m * z[1], d + c.alt_noise_m * z[2]
        )
        vn, ve, vd = truth.vel_ned_mps
        s = c.vel_noise_mps
        g = self.glitch
        return GpsSample(
            time_s,
            GPS_FIX_3D,
            lat + g[0],
            lon + g[1],
            alt + g[2],
            (vn + s * z[3], ve + s * z[4], vd + s * z[5]),
            c.satellites,
            c.hdop,
        )


class Imu:
    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        bias = rng.standard_normal(6)
        self.accel_bias_mps2 = tuple(float(b) * config.accel_bias_mps2 for b in bias[:3])
        self.gyro_bias_rps = tuple(float(b) * config.gyro_bias_rps for b in bias[3:])
        self._noise = GaussianBlocks(rng, 6)

    def sample(self, time_s: float, truth: AirframeState) -> ImuSample:
        c = self.config
        z = self._noise.row()
        f, w = truth.specific_force_frd_mps2, truth.rates_frd_rps
        ab, gb = self.accel_bias_mps2, self.gyro_bias_rps
        an, gn = c.accel_noise_mps2, c.gyro_noise_rps
        accel = (f[0] + ab[0] + an * z[0], f[1] + ab[1] + an * z[1], f[2] + ab[2] + an * z[2])
        gyro = (w[0] + gb[0] + gn * z[3], w[1] + gb[1] + gn * z[4], w[2] + gb[2] + gn * z[5])
        return tuple.__new__(ImuSample, (time_s, accel, gyro))  # as in Airframe.state


class Ahrs:
    """The autopilot's attitude estimate: truth plus a small white error."""

    def __init__(self, config: AhrsConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._noise = GaussianBlocks(rng, 3)

    def sample(self, time_s: float, truth: AirframeState) -> AttitudeSample:
        s = self.config.attitude_noise_rad
        z = self._noise.row()
        roll, pitch, yaw = (
            truth.roll_rad + s * z[0],
            truth.pitch_rad + s * z[1],
            truth.yaw_rad + s * z[2],
        )
        return tuple.__new__(AttitudeSample, (time_s, roll, pitch, yaw, truth.rates_frd_rps))
