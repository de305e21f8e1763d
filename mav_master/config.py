"""The master's configuration (``params/master.toml``), checked on load."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from flightsim.config import PARAMS_DIR, load_toml, require

DEFAULT_MASTER = PARAMS_DIR / "master.toml"


@dataclass(frozen=True)
class LinkConfig:
    sysid: int
    compid: int
    slave_sysid: int
    heartbeat_hz: float


@dataclass(frozen=True)
class ActionConfig:
    forward_speed_mps: float
    turn_deg: float
    period_s: float
    separation_m: float
    resend_hz: float

    def __post_init__(self) -> None:
        require(self.period_s > 0.0, "actions.period_s must be positive")
        require(self.separation_m > 0.0, "actions.separation_m must be positive")
        require(self.resend_hz >= 2.0, "actions.resend_hz must be at least 2 (GUID_TIMEOUT)")


@dataclass(frozen=True)
class MissionConfig:
    goal_n_m: float
    goal_e_m: float
    takeoff_alt_m: float
    goal_radius_m: float
    settle_s: float
    stale_s: float
    ready_timeout_s: float
    ready_pos_sigma_m: float
    max_flight_s: float


@dataclass(frozen=True)
class EstimatorConfig:
    accel_noise_psd_m2ps3: float
    gps_pos_noise_m: float
    gps_alt_noise_m: float
    gps_vel_noise_mps: float
    gate_sigma: float
    imu_rate_hz: float


@dataclass(frozen=True)
class MasterConfig:
    link: LinkConfig
    actions: ActionConfig
    mission: MissionConfig
    estimator: EstimatorConfig


def load_master(path: Path = DEFAULT_MASTER) -> MasterConfig:
    return load_toml(MasterConfig, Path(path))
