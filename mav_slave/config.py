"""The slave's configuration (``params/slave.toml``), checked on load."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mav_common.config import PARAMS_DIR, load_toml, require

DEFAULT_SLAVE = PARAMS_DIR / "slave.toml"


@dataclass(frozen=True)
class SlaveLinkConfig:
    sysid: int
    compid: int
    master_sysid: int
    master_compid: int


@dataclass(frozen=True)
class LimitsConfig:
    max_speed_mps: float
    max_yaw_rate_dps: float
    max_takeoff_alt_m: float
    max_climb_mps: float


@dataclass(frozen=True)
class FailsafeConfig:
    fs_timeout_s: float
    land_after_s: float

    def __post_init__(self) -> None:
        require(self.fs_timeout_s > 0.0, "failsafe.fs_timeout_s must be positive")


@dataclass(frozen=True)
class SlaveConfig:
    link: SlaveLinkConfig
    limits: LimitsConfig
    failsafe: FailsafeConfig


def load_slave(path: Path = DEFAULT_SLAVE) -> SlaveConfig:
    return load_toml(SlaveConfig, Path(path))
