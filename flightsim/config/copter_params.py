"""ArduCopter-named autopilot parameters, read from ``NAME VALUE`` lines (``params/copter.parm``).

Units follow ArduPilot's own: cm, cm/s, cm/s/s, centidegrees, deg/s and seconds, so that a value
copied from a real ArduCopter means the same thing here. The file must name every parameter
once; an unknown name, a repeated name, a missing name or a value that is not a finite number
stops the program with a ConfigError naming the file and line.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from mav_common.config import PARAMS_DIR
from mav_common.errors import ConfigError

DEFAULT_PARM = PARAMS_DIR / "copter.parm"


@dataclass
class CopterParams:
    """The built-in autopilot's parameters; see ``params/copter.parm`` for each one's meaning."""

    SCHED_LOOP_RATE: float
    ARMING_CHECK: float
    DISARM_DELAY: float
    ANGLE_MAX: float
    MOT_THST_HOVER: float
    MOT_SPIN_ARM: float
    MOT_SPIN_MIN: float
    MOT_SPIN_MAX: float
    PSC_POSXY_P: float
    PSC_VELXY_P: float
    PSC_VELXY_I: float
    PSC_VELXY_D: float
    PSC_VELXY_IMAX: float
    PSC_POSZ_P: float
    PSC_VELZ_P: float
    PSC_ACCZ_P: float
    PSC_ACCZ_I: float
    PSC_ACCZ_IMAX: float
    ATC_ANG_RLL_P: float
    ATC_ANG_PIT_P: float
    ATC_ANG_YAW_P: float
    ATC_RAT_RLL_P: float
    ATC_RAT_RLL_I: float
    ATC_RAT_RLL_D: float
    ATC_RAT_PIT_P: float
    ATC_RAT_PIT_I: float
    ATC_RAT_PIT_D: float
    ATC_RAT_YAW_P: float
    ATC_RAT_YAW_I: float
    ATC_RAT_YAW_D: float
    ATC_RATE_R_MAX: float
    ATC_RATE_P_MAX: float
    ATC_RATE_Y_MAX: float
    WPNAV_SPEED: float
    WPNAV_SPEED_UP: float
    WPNAV_SPEED_DN: float
    WPNAV_ACCEL: float
    WPNAV_RADIUS: float
    RTL_ALT: float
    RTL_CLIMB_MIN: float
    RTL_SPEED: float
    RTL_LOIT_TIME: float
    RTL_ALT_FINAL: float
    AUTO_OPTIONS: float
    FLTMODE_GCSBLOCK: float
    BATT_CAPACITY: float
    BATT_ARM_VOLT: float
    BATT_LOW_VOLT: float
    BATT_LOW_TIMER: float
    BATT_LOW_MAH: float
    BATT_FS_LOW_ACT: float
    LAND_SPEED: float
    LAND_SPEED_HIGH: float
    LAND_ALT_LOW: float
    GUID_TIMEOUT: float
    FS_GCS_ENABLE: float
    FS_GCS_TIMEOUT: float
    MAV_GCS_SYSID: float
    FS_EKF_ACTION: float
    FS_EKF_THRESH: float
    EK3_POS_I_GATE: float
    EK3_POSNE_M_NSE: float

    def names(self) -> list[str]:
        """Parameter names in declaration order (the PARAM protocol's index order)."""
        return [f.name for f in dataclasses.fields(self)]


_NAMES = frozenset(f.name for f in dataclasses.fields(CopterParams))
# Parameters that take only some values here: the rest are ArduCopter's, not supported.
_CHOICES = {
    "BATT_FS_LOW_ACT": {0: "warn only", 1: "LAND", 2: "RTL"},
    "FS_GCS_ENABLE": {0: "disabled", 1: "RTL", 5: "LAND"},
    "FS_EKF_ACTION": {1: "LAND"},
}


# Parameters with a range, as ArduPilot documents it.
_RANGES = {
    "MOT_THST_HOVER": (0.2, 0.8),
    "BATT_CAPACITY": (0.0, 1e6),
    "FS_GCS_TIMEOUT": (2.0, 120.0),
    "MAV_GCS_SYSID": (1.0, 255.0),
    "FS_EKF_THRESH": (0.0, 1.0),
}


def value_refusal(name: str, value: float) -> str | None:
    """Why ``value`` cannot be ``name``'s here (None: it can)."""
    low, high = _RANGES.get(name, (-math.inf, math.inf))
    if not low <= value <= high:
        return f"{name} = {value:g} is outside {low:g}..{high:g}"
    choices = _CHOICES.get(name)
    if choices is not None and value not in choices:
        listed = ", ".join(f"{k} ({v})" for k, v in choices.items())
        return f"{name} = {value:g} is not supported: {listed}"
    return None


def parse_parm(text: str, source: str) -> CopterParams:
    """Parse ArduPilot ``NAME VALUE`` (or ``NAME,VALUE``) lines; ``#`` starts a comment."""
    values: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            raise ConfigError(f"{source}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r}")
        name, text_value = parts
        if name not in _NAMES:
            raise ConfigError(f"{source}:{lineno}: unknown parameter {name!r}")
        if name in values:
            raise ConfigError(f"{source}:{lineno}: {name} is set twice")
        try:
            value = float(text_value)
        except ValueError:
            raise ConfigError(
                f"{source}:{lineno}: {name} value {text_value!r} is not a number"
            ) from None
        if not math.isfinite(value):
            raise ConfigError(f"{source}:{lineno}: {name} value {text_value!r} is not finite")
        refusal = value_refusal(name, value)
        if refusal is not None:
            raise ConfigError(f"{source}:{lineno}: {refusal}")
        values[name] = value
    missing = [f.name for f in dataclasses.fields(CopterParams) if f.name not in values]
    if missing:
        raise ConfigError(f"{source}: missing parameter(s) {', '.join(missing)}")
    return CopterParams(**values)


def load_parm(path: Path = DEFAULT_PARM) -> CopterParams:
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such parameter file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None
    return parse_parm(text, str(path))
