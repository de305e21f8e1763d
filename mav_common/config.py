"""Strict loading of TOML files into dataclasses.

Every key must be known, every field must be present and of the declared type: a typo or a
missing value stops the program with a ConfigError that names the file and the key, and
nothing silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, TypeVar

from mav_common.errors import ConfigError

T = TypeVar("T")

_HERE = Path(__file__).resolve().parent
# The bundled defaults: inside the installed package (a wheel carries params/ as
# mav_common/params), or beside the packages in a source checkout.
PARAMS_DIR = _HERE / "params" if (_HERE / "params").is_dir() else _HERE.parent / "params"


def _check_value(where: str, expected: Any, value: Any) -> Any:
    if typing.get_origin(expected) is tuple:
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{where} must be a non-empty list")
        (item,) = {a for a in typing.get_args(expected) if a is not Ellipsis}
        return tuple(_check_value(f"{where}[{i}]", item, v) for i, v in enumerate(value))
    if dataclasses.is_dataclass(expected):
        if not isinstance(value, dict):
            raise ConfigError(f"{where} must be a table")
        return from_mapping(expected, value, where)
    if expected is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, not {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be finite, not {value!r}")
        return float(value)
    if expected is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be a whole number, not {value!r}")
        return value
    if expected is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, not {value!r}")
        return value
    if expected is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, not {value!r}")
        return value
    raise TypeError(f"unsupported config field type {expected!r} at {where}")


def from_mapping(cls: type[T], data: dict[str, Any], where: str) -> T:
    """Build dataclass ``cls`` from ``data``, rejecting unknown, missing and mistyped keys."""
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(fields))})"
        )
    missing = sorted(fields - set(data))
    if missing:
        raise ConfigError(f"{where}: missing key {missing[0]!r}")
    values = {}
    for name in fields:
        expected = hints[name]
        values[name] = _check_value(f"{where}.{name}", expected, data[name])
    try:
        return cls(**values)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def load_toml(cls: type[T], path: Path) -> T:
    """Read ``path`` as TOML into dataclass ``cls``."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return from_mapping(cls, data, str(path))


def require(condition: bool, message: str) -> None:
    """Raise ValueError (turned into a ConfigError naming the file) unless ``condition``."""
    if not condition:
        raise ValueError(message)
