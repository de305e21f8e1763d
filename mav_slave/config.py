"""The slave's configuration (``params/slave.toml``), checked on load."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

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
class UplinkConfig:
    """What the relay sends up the radio: these messages only, each stream at most
    ``max_stream_hz`` of the autopilot's clock."""

    messages: tuple[str, ...]
    max_stream_hz: float

    def __post_init__(self) -> None:
        known = {m.msgname for m in mavlink.mavlink_map.values()}
        unknown = [name for name in self.messages if name not in known]
        require(not unknown, f"uplink.messages: no MAVLink message is called {unknown[:1]}")
        require(self.max_stream_hz > 0.0, "uplink.max_stream_hz must be positive")


@dataclass(frozen=True)
class SlaveConfig:
    link: SlaveLinkConfig
    limits: LimitsConfig
    failsafe: FailsafeConfig
    uplink: UplinkConfig


def load_slave(path: Path = DEFAULT_SLAVE) -> SlaveConfig:
    return load_toml(SlaveConfig, Path(path))
