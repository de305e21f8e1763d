"""ArduPilot SITL's ``SIM_`` parameters that this simulator models: the faults a test injects
and the weather, one set per vehicle, settable while it flies (PARAM_SET; MAVProxy's
``param set SIM_GPS1_ENABLE 0``).

Names, units, meanings and defaults are ArduPilot's (its "Using Simulation Parameters to
Control the Simulation" page and libraries/SITL), but for SIM_BATT_CAP_AH, which here is the
pack's modelled capacity (world.toml) rather than 0 for "unlimited":

- SIM_GPS1_ENABLE: 0 and the GPS reports no fix (fix type 0, 3 satellites), as SITL's does;
- SIM_GPS1_GLTCH_X, _Y, _Z: a glitch, added to the GPS's latitude and longitude (degrees)
  and altitude (m);
- SIM_ENGINE_FAIL, SIM_ENGINE_MUL: the motors in the mask (bit 0: motor 1, ArduCopter's
  quad-X numbering) have their command scaled by the multiplier;
- SIM_BATT_VOLTAGE: the pack's resting voltage; setting it sets the pack's charge to match;
- SIM_BATT_CAP_AH: the pack's capacity;
- SIM_TETHER_CUT: 1 cuts this vehicle's tether to the object (flightsim's own: ArduPilot's
  SITL carries no object between two vehicles);
- SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB: a steady wind from a true bearing, on top of
  world.toml's ``[wind]``, and a turbulence intensity (MIL-F-8785C's wind speed at 20 ft, as
  ``[wind]``'s ``turbulence_w20_mps``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass

from mav_common.cli import SITL_FAULT_DEFAULTS, FaultSpec, fault_spec

MOTORS = 4  # the F450's: motor i is ESC i of aircraft/rate_mixer.xml
_ENGINE_MASK_MAX = 2**MOTORS - 1


@dataclass
class SimParams:
    """One vehicle's SIM_ parameters (see the module's docstring)."""

    SIM_GPS1_ENABLE: float = 1.0
    SIM_GPS1_GLTCH_X: float = 0.0  # deg of latitude
    SIM_GPS1_GLTCH_Y: float = 0.0  # deg of longitude
    SIM_GPS1_GLTCH_Z: float = 0.0  # m
    SIM_ENGINE_FAIL: float = 0.0  # bitmask of motors
    SIM_ENGINE_MUL: float = 0.0  # their command's multiplier, 0..1
    SIM_BATT_VOLTAGE: float = 12.6  # V
    SIM_BATT_CAP_AH: float = 3.3  # Ah
    SIM_TETHER_CUT: float = 0.0  # 1: cut
    SIM_WIND_SPD: float = 0.0  # m/s
    SIM_WIND_DIR: float = 180.0  # deg true, where it blows from
    SIM_WIND_TURB: float = 0.0  # m/s

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @property
    def gps_glitch(self) -> tuple[float, float, float]:
        """What the glitch adds to the GPS's (latitude deg, longitude deg, altitude m)."""
        return self.SIM_GPS1_GLTCH_X, self.SIM_GPS1_GLTCH_Y, self.SIM_GPS1_GLTCH_Z

    def motor_multipliers(self) -> list[float]:
        """Each motor's command multiplier, motor 1 first."""
        mask = int(self.SIM_ENGINE_FAIL)
        return [self.SIM_ENGINE_MUL if mask >> i & 1 else 1.0 for i in range(MOTORS)]

    def wind_ne_mps(self) -> tuple[float, float]:
        """The steady wind's velocity, north and east: the air moves away from SIM_WIND_DIR."""
        towards = math.radians(self.SIM_WIND_DIR + 180.0)
        return self.SIM_WIND_SPD * math.cos(towards), self.SIM_WIND_SPD * math.sin(towards)


NAMES = frozenset(SimParams.names())

# Each parameter's range, inclusive; the integer ones take whole values only.
_RANGES = {
    "SIM_GPS1_ENABLE": (0.0, 1.0),
    "SIM_GPS1_GLTCH_X": (-1.0, 1.0),
    "SIM_GPS1_GLTCH_Y": (-1.0, 1.0),
    "SIM_GPS1_GLTCH_Z": (-1000.0, 1000.0),
    "SIM_ENGINE_FAIL": (0.0, float(_ENGINE_MASK_MAX)),
    "SIM_ENGINE_MUL": (0.0, 1.0),
    "SIM_BATT_VOLTAGE": (0.0, 100.0),
    "SIM_BATT_CAP_AH": (0.001, 1000.0),
    "SIM_TETHER_CUT": (0.0, 1.0),
    "SIM_WIND_SPD": (0.0, 20.0),
    "SIM_WIND_DIR": (-360.0, 360.0),
    "SIM_WIND_TURB": (0.0, 30.0),
}
_WHOLE = frozenset({"SIM_GPS1_ENABLE", "SIM_ENGINE_FAIL", "SIM_TETHER_CUT"})


def value_refusal(name: str, value: float) -> str | None:
    """Why ``value`` cannot be ``name``'s (None: it can)."""
    low, high = _RANGES[name]
    if not low <= value <= high:
        return f"{name} = {value:g} is outside {low:g}..{high:g}"
    if name in _WHOLE and value != int(value):
        return f"{name} = {value:g} must be a whole number"
    return None


M_PER_DEG_LAT = 111_320.0  # a degree of latitude, near enough for a glitch's size


def gps_glitch_settings(
    north_m: float, east_m: float = 0.0, lat_deg: float = 0.0
) -> dict[str, float]:
    """SIM_GPS1_GLTCH_X and _Y (degrees) for a glitch ``north_m``, ``east_m`` off, at
    latitude ``lat_deg``."""
    east_deg = east_m / (M_PER_DEG_LAT * math.cos(math.radians(lat_deg)))
    return {"SIM_GPS1_GLTCH_X": north_m / M_PER_DEG_LAT, "SIM_GPS1_GLTCH_Y": east_deg}


def fault_settings(kind: str, value: float | None) -> dict[str, float]:
    """The SIM_ parameters, and their values, that make a ``--fault`` of ``kind``: metres
    north for a glitch, the multiplier of motor 1, the pack's resting voltage."""
    level = SITL_FAULT_DEFAULTS[kind] if value is None else value
    if kind == "gps-off":
        return {"SIM_GPS1_ENABLE": 0.0}
    if kind == "gps-glitch":
        return gps_glitch_settings(level)
    if kind == "motor":
        return {"SIM_ENGINE_FAIL": 1.0, "SIM_ENGINE_MUL": level}
    if kind == "tether-cut":
        return {"SIM_TETHER_CUT": 1.0}
    return {"SIM_BATT_VOLTAGE": level}


def sitl_fault(text: str) -> FaultSpec:
    """An argparse type: a ``--fault`` the SITL makes, with its value in its parameters' range."""
    fault = fault_spec(SITL_FAULT_DEFAULTS)(text)
    for name, value in fault_settings(fault.kind, fault.value).items():
        refusal = value_refusal(name, value)
        if refusal is not None:
            raise argparse.ArgumentTypeError(f"{text!r}: {refusal}")
    return fault


def add_sitl_faults(parser: argparse._ActionsContainer) -> None:
    parser.add_argument(
        "--fault",
        type=sitl_fault,
        action="append",
        default=[],
        metavar="T:KIND[=VALUE]:DRONE",
        help="make a fault at T s (simulated) on drone 1 or 2, by its SIM_ parameters: "
        "gps-off; gps-glitch[=M] (M m north, 10); motor[=MUL] (motor 1's command times MUL, "
        "0.6); battery[=V] (the pack's resting voltage, 10 V); tether-cut (the drone's "
        "tether to the object). Repeatable",
    )
