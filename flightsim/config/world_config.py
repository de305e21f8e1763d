"""The world's configuration (``params/world.toml``) as dataclasses, checked on load."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from mav_common.config import PARAMS_DIR, load_toml, require
from mav_common.errors import ConfigError

DEFAULT_WORLD = PARAMS_DIR / "world.toml"


@dataclass(frozen=True)
class PhysicsConfig:
    rate_hz: int

    def __post_init__(self) -> None:
        require(self.rate_hz >= 200, "physics.rate_hz must be at least 200")


@dataclass(frozen=True)
class AirframeConfig:
    model: str
    attach_below_cg_m: float
    gear_height_m: float


@dataclass(frozen=True)
class FormationConfig:
    separation_m: float
    start_heading_deg: float

    def __post_init__(self) -> None:
        require(self.separation_m > 0.0, "formation.separation_m must be positive")


@dataclass(frozen=True)
class HomeConfig:
    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        require(-89.0 <= self.lat_deg <= 89.0, "home.lat_deg must lie within -89..89")
        require(-180.0 <= self.lon_deg <= 180.0, "home.lon_deg must lie within -180..180")


@dataclass(frozen=True)
class PayloadConfig:
    mass_kg: float
    tether_length_m: float
    tether_stiffness_n_per_m: float
    tether_damping_n_s_per_m: float
    tension_limit_n: float
    drag_n_s_per_m: float
    liftoff_height_m: float
    set_down_speed_mps: float
    substeps: int

    def __post_init__(self) -> None:
        require(self.mass_kg > 0.0, "payload.mass_kg must be positive")
        require(self.set_down_speed_mps > 0.0, "payload.set_down_speed_mps must be positive")
        require(self.tether_length_m > 0.0, "payload.tether_length_m must be positive")
        require(
            self.tether_stiffness_n_per_m > 0.0, "payload.tether_stiffness_n_per_m must be positive"
        )
        require(
            self.tether_damping_n_s_per_m >= 0.0, "payload.tether_damping_n_s_per_m must be >= 0"
        )
        require(self.tension_limit_n > 0.0, "payload.tension_limit_n must be positive")
        require(self.substeps >= 1, "payload.substeps must be at least 1")


@dataclass(frozen=True)
class ContactsConfig:
    rate_hz: int
    collision_radius_m: float
    payload_touch_radius_m: float
    airborne_height_m: float


@dataclass(frozen=True)
class GpsConfig:
    rate_hz: int
    fix_delay_s: float
    pos_noise_m: float
    alt_noise_m: float
    vel_noise_mps: float
    satellites: int
    hdop: float

    def __post_init__(self) -> None:
        require(5 <= self.rate_hz <= 10, "gps.rate_hz must lie within 5..10")


@dataclass(frozen=True)
class ImuConfig:
    rate_hz: int
    accel_noise_mps2: float
    accel_bias_mps2: float
    gyro_noise_rps: float
    gyro_bias_rps: float

    def __post_init__(self) -> None:
        require(self.rate_hz >= 100, "imu.rate_hz must be at least 100")


@dataclass(frozen=True)
class AhrsConfig:
    attitude_noise_rad: float


@dataclass(frozen=True)
class WindConfig:
    velocity_ne_mps: tuple[float, float]
    turbulence_w20_mps: float  # MIL-F-8785C's W20 (flightsim/world/turbulence.py); 0: none

    def __post_init__(self) -> None:
        require(
            len(self.velocity_ne_mps) == 2 and math.hypot(*self.velocity_ne_mps) <= 20.0,
            "wind.velocity_ne_mps is [north, east], at most 20 m/s",
        )
        require(0.0 <= self.turbulence_w20_mps <= 30.0, "wind.turbulence_w20_mps lies within 0..30")

    @property
    def calm(self) -> bool:
        return self.velocity_ne_mps == (0.0, 0.0) and self.turbulence_w20_mps == 0.0


@dataclass(frozen=True)
class BatteryConfig:
    cells: int
    capacity_mah: float
    start_charge: float
    start_charge_sigma: float
    hover_current_a: float
    avionics_current_a: float
    internal_resistance_ohm: float
    voltage_noise_v: float

    def __post_init__(self) -> None:
        require(1 <= self.cells <= 14, "battery.cells lies within 1..14")
        require(self.capacity_mah > 0.0, "battery.capacity_mah must be positive")
        require(0.0 < self.start_charge <= 1.0, "battery.start_charge lies within 0..1")
        require(self.start_charge_sigma >= 0.0, "battery.start_charge_sigma must be >= 0")
        require(self.hover_current_a > 0.0, "battery.hover_current_a must be positive")
        require(self.avionics_current_a >= 0.0, "battery.avionics_current_a must be >= 0")
        require(self.internal_resistance_ohm >= 0.0, "battery.internal_resistance_ohm >= 0")
        require(self.voltage_noise_v >= 0.0, "battery.voltage_noise_v must be >= 0")


@dataclass(frozen=True)
class TruthLogConfig:
    rate_hz: int

    def __post_init__(self) -> None:
        require(self.rate_hz >= 50, "truth_log.rate_hz must be at least 50")


@dataclass(frozen=True)
class WorldConfig:
    seed: int
    physics: PhysicsConfig
    airframe: AirframeConfig
    formation: FormationConfig
    home: HomeConfig
    payload: PayloadConfig
    contacts: ContactsConfig
    gps: GpsConfig
    imu: ImuConfig
    ahrs: AhrsConfig
    wind: WindConfig
    battery: BatteryConfig
    truth_log: TruthLogConfig


def check_divides(physics_hz: int, rates_hz: dict[str, float]) -> None:
    """Every rate must divide the physics rate, so that each runs on whole steps."""
    for name, rate in rates_hz.items():
        if rate <= 0 or physics_hz % rate != 0 or rate != int(rate):
            raise ConfigError(
                f"{name} = {rate:g} Hz does not divide physics.rate_hz = {physics_hz} Hz"
            )


def with_overrides(
    config: WorldConfig,
    velocity_ne_mps: tuple[float, float] | None = None,
    mass_kg: float | None = None,
) -> WorldConfig:
    """``config`` with the command line's ``--wind`` (its steady wind) and ``--object-kg``
    (the object's mass) in place of its own (None: as it is); checked as the file is."""
    if velocity_ne_mps is not None:
        config = _replaced(config, "wind", "--wind", velocity_ne_mps=tuple(velocity_ne_mps))
    if mass_kg is not None:
        config = _replaced(config, "payload", "--object-kg", mass_kg=mass_kg)
    return config


def _replaced(config: WorldConfig, section: str, flag: str, **changes: object) -> WorldConfig:
    try:
        part = dataclasses.replace(getattr(config, section), **changes)
    except ValueError as exc:
        raise ConfigError(f"{flag}: {exc}") from None
    return dataclasses.replace(config, **{section: part})


def load_world(path: Path = DEFAULT_WORLD) -> WorldConfig:
    config = load_toml(WorldConfig, Path(path))
    check_divides(
        config.physics.rate_hz,
        {
            "contacts.rate_hz": config.contacts.rate_hz,
            "gps.rate_hz": config.gps.rate_hz,
            "imu.rate_hz": config.imu.rate_hz,
            "truth_log.rate_hz": config.truth_log.rate_hz,
        },
    )
    return config
