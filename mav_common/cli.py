"""What every command line of the project shares: one-line errors and checked numbers."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import NoReturn

from mav_common.errors import UserError

# argparse's test for "a negative number, so a value", widened to comma-separated numbers.
_NUMBER = r"(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?"
NUMBER_LIST = re.compile(rf"^-{_NUMBER}(,-?{_NUMBER})*$")


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line on stderr (``PROG: error: ...``) and exit 2.

    Subcommand parsers are of the same class, so every level of a command behaves alike. A
    list of numbers that starts with a minus (``--goal -26,-15``, a goal behind home) is a
    value, as a lone negative number already is, not an unknown option.
    """

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003 (argparse's own)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NUMBER_LIST

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def number(
    low: float = -math.inf, high: float = math.inf, *, low_open: bool = False
) -> Callable[[str], float]:
    """An argparse type: a finite number within [low, high] (or (low, high] if ``low_open``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        below = value <= low if low_open else value < low
        if not math.isfinite(value) or below or value > high:
            bracket = "(" if low_open else "["
            raise argparse.ArgumentTypeError(f"{text!r} is not within {bracket}{low:g}, {high:g}]")
        return value

    return parse


def whole(low: int = 0, high: int = sys.maxsize) -> Callable[[str], int]:
    """An argparse type: a whole number within [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{text!r} is not within [{low}, {high}]")
        return value

    return parse


WIND_HELP = "steady wind, the air's velocity north and east in m/s (default: world.toml)"
OBJECT_HELP = "the carried object's mass in kg (default: world.toml's payload.mass_kg)"


def goal_ne_alt(text: str) -> tuple[float, ...]:
    """An argparse type: a goal N,E[,ALT] in metres from home."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N,E[,ALT] in metres, got {text!r}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected N,E[,ALT] in metres, got {text!r}")
    return values


def wind_ne(text: str) -> tuple[float, float]:
    """An argparse type: the air's velocity N,E in m/s ("0,5": from the west, at 5 m/s)."""
    try:
        north, east = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N,E in m/s, got {text!r}") from None
    if not (math.isfinite(north) and math.isfinite(east)):
        raise argparse.ArgumentTypeError(f"expected N,E in m/s, got {text!r}")
    return north, east


def outage(text: str) -> tuple[float, float]:
    """An argparse type: START_S:DURATION_S, a radio outage on simulated time."""
    try:
        start, duration = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START_S:DURATION_S, got {text!r}") from None
    if not (math.isfinite(start + duration) and start >= 0.0 and duration > 0.0):
        raise argparse.ArgumentTypeError(f"expected START_S:DURATION_S, got {text!r}")
    return start, duration


RADIO_FAULTS = ("loss", "latency_ms", "jitter_ms", "outage", "baud", "air_kbps", "seed")


# The ``--fault`` kinds the SITL makes by its SIM_ parameters (flightsim/config/sim_params.py), and
# the value each takes when none is given.
SITL_FAULT_DEFAULTS = {
    "gps-off": None,
    "gps-glitch": 10.0,
    "motor": 0.6,
    "battery": 10.0,
    "tether-cut": None,
}


@dataclass(frozen=True)
class FaultSpec:
    """``--fault T:KIND[=VALUE]:DRONE``: a fault of one kind, at simulated time ``at_s``, on
    drone ``drone``; ``value`` None when the kind's own default is meant."""

    at_s: float
    kind: str
    value: float | None
    drone: int

    def __str__(self) -> str:
        value = "" if self.value is None else f"={self.value:g}"
        return f"{self.at_s:g}:{self.kind}{value}:{self.drone}"


def fault_spec(kinds: Collection[str]) -> Callable[[str], FaultSpec]:
    """An argparse type: ``T:KIND[=VALUE]:DRONE`` with KIND one of ``kinds`` and DRONE 1 or 2."""
    listed = ", ".join(sorted(kinds))

    def parse(text: str) -> FaultSpec:
        parts = text.split(":")
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"{text!r} is not T:KIND[=VALUE]:DRONE")
        at, kind_value, drone = parts
        kind, _, value = kind_value.partition("=")
        if kind not in kinds:
            raise argparse.ArgumentTypeError(f"{text!r}: the fault {kind!r} is not one of {listed}")
        try:
            at_s, level = number(0.0)(at), number()(value) if value else None
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{text!r}: T and VALUE: {exc}") from None
        if drone not in ("1", "2"):
            raise argparse.ArgumentTypeError(f"{text!r}: DRONE is 1 or 2")
        return FaultSpec(at_s, kind, level, int(drone))

    return parse


def add_instance(parser: argparse.ArgumentParser, what: str) -> None:
    """``-I/--instance N``: every port moved by 10 N, as ArduPilot SITL's ``-I``."""
    parser.add_argument(
        "-I",
        "--instance",
        type=whole(0, 400),
        default=0,
        metavar="N",
        help=f"move every port by 10 N, {what}; default 0",
    )


def add_radio_faults(parser: argparse._ActionsContainer, prefix: str = "") -> None:
    """The faulty radio channel's options: ``flightsim radio``'s, and ``mav-master
    session``'s with the prefix "radio-", which it hands on to ``flightsim radio``."""
    parser.add_argument(
        f"--{prefix}loss",
        type=number(0.0, 0.99),
        default=0.0,
        help="each frame lost with this probability",
    )
    parser.add_argument(
        f"--{prefix}latency-ms",
        type=number(0.0, 10_000.0),
        default=0.0,
        help="each frame's delay, ms",
    )
    parser.add_argument(
        f"--{prefix}jitter-ms",
        type=number(0.0, 10_000.0),
        default=0.0,
        help="± this on the delay, uniform",
    )
    parser.add_argument(
        f"--{prefix}outage",
        type=outage,
        action="append",
        default=[],
        metavar="START_S:DURATION_S",
        help="no frame passes, either way, from START_S for DURATION_S (simulated); repeatable",
    )
    parser.add_argument(
        f"--{prefix}baud",
        type=whole(0, 4_000_000),
        default=0,
        help="a SiK telemetry radio pair on UARTs at this rate (57600 is the usual): each "
        "frame through its UART, then its turn on the half-duplex air; beyond the radio's "
        "buffer, lost (default 0: no bandwidth limit)",
    )
    parser.add_argument(
        f"--{prefix}air-kbps",
        type=number(1.0, 1000.0),
        default=64.0,
        help="the SiK radios' AIR_SPEED, kbit/s (default 64, SiK's own)",
    )
    parser.add_argument(f"--{prefix}seed", type=whole(0, 2**31 - 1), default=0, help="its seed")


def radio_fault_argv(args: argparse.Namespace, prefix: str) -> list[str]:
    """``flightsim radio``'s arguments for the faults in ``args`` (read with ``prefix``);
    empty when there are none."""
    values = {name: getattr(args, prefix.replace("-", "_") + name) for name in RADIO_FAULTS}
    if not (values["loss"] or values["latency_ms"] or values["outage"] or values["baud"]):
        return []
    if values["jitter_ms"] > values["latency_ms"]:
        raise UserError(f"--{prefix}jitter-ms must not exceed --{prefix}latency-ms")
    argv = ["--loss", f"{values['loss']:g}", "--seed", str(values["seed"])]
    argv += ["--latency-ms", f"{values['latency_ms']:g}", "--jitter-ms", f"{values['jitter_ms']:g}"]
    for start, duration in values["outage"]:
        argv += ["--outage", f"{start:g}:{duration:g}"]
    if values["baud"]:
        argv += ["--baud", str(values["baud"]), "--air-kbps", f"{values['air_kbps']:g}"]
    return argv


# The packages that only an extra installs (pyproject.toml), and the extra.
EXTRAS = {
    "torch": "learn",
    "gymnasium": "learn",
    "tqdm": "learn",
    "tensorboard": "learn",
    "jsbsim": "sim",
    "stable_baselines3": "compare",
    "ray": "compare",
}


def run_command(prog: str, command: Callable[[], int]) -> int:
    """Run a command-line program's work: a UserError, or a package this install lacks,
    becomes one line on stderr and exit status 2, Ctrl-C exit status 130; never a traceback."""
    try:
        return command()
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = EXTRAS.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(
            f"{prog}: error: this command needs {exc.name}, which this install lacks: "
            f"pip install 'master-slave-carry[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
