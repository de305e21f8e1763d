"""The whole stack's command of ``mav-master``: ``session``."""

from __future__ import annotations

import argparse
import os
import signal
import time
from pathlib import Path

from mav_common.cli import (
    OBJECT_HELP,
    SITL_FAULT_DEFAULTS,
    WIND_HELP,
    add_instance,
    add_radio_faults,
    fault_spec,
    goal_ne_alt,
    number,
    radio_fault_argv,
    wind_ne,
)
from mav_common.errors import UserError
from mav_master.config import MasterConfig
from mav_master.mission.outcome import ExitCode
from mav_master.policy.policy_choice import DEFAULT, load_policy
from mav_master.stack.session_faults import KINDS as SESSION_FAULTS


def add_commands(sub: argparse._SubParsersAction) -> None:
    ses = sub.add_parser("session", help="the whole mission: SITL, slave and master, one command")
    ses.add_argument(
        "--speedup",
        type=number(0.0, 1000.0, low_open=True),
        default=10.0,
        help="simulation speed (default 10)",
    )
    ses.add_argument("--goal", type=goal_ne_alt, default=None, help="N,E metres from home")
    ses.add_argument("--policy", default=DEFAULT, help="'default', 'scripted' or a file")
    ses.add_argument(
        "--world",
        type=Path,
        default=None,
        help="the SITL's world TOML file (default: the bundled one)",
    )
    ses.add_argument("--wind", type=wind_ne, default=None, metavar="N,E", help=WIND_HELP)
    ses.add_argument(
        "--object-kg", type=number(0.0, 5.0, low_open=True), default=None, help=OBJECT_HELP
    )
    add_instance(ses, "the SITL's and the radio link's (14700): sessions side by side")
    radio = ses.add_argument_group("the radio link between the companions, made faulty (seeded)")
    add_radio_faults(radio, "radio-")
    ses.add_argument(
        "--fault",
        type=fault_spec((*SITL_FAULT_DEFAULTS, *SESSION_FAULTS)),
        action="append",
        default=[],
        metavar="T:KIND[=VALUE]:DRONE",
        help="make a fault at T s (simulated) on drone 1 or 2: the SITL's (gps-off, "
        "gps-glitch[=M], motor[=MUL], battery[=V], tether-cut: flightsim sitl --help), or "
        "master-dies, slave-dies (the companion killed), gcs-rtl (a ground station sets RTL), "
        "low-battery (a ground station raises BATT_LOW_VOLT, with BATT_FS_LOW_ACT RTL). "
        "Repeatable; the "
        f"exit code is then {ExitCode.ABORTED}, or {ExitCode.DROPPED} if the object dropped",
    )
    ses.add_argument(
        "--ardupilot",
        type=Path,
        nargs="?",
        const=Path(os.environ.get("ARDUCOPTER", "")),
        default=None,
        metavar="PATH",
        help="fly the real ArduCopter SITL binary at PATH (default: $ARDUCOPTER) on the world, "
        "one instance per drone over ArduPilot's JSON physics interface, instead of "
        "flightsim's autopilot",
    )
    ses.add_argument("--out", type=Path, default=None, help="run folder (default runs/session-*)")

    ses.set_defaults(run=_session)


def _cpu_line(account: dict[str, object]) -> str:
    """A companion's CPU account in one line: per cent of a core per second, by part."""
    parts = account.get("parts_core_percent") or {}
    by_part = ", ".join(f"{k} {v:.2f}" for k, v in sorted(parts.items(), key=lambda kv: -kv[1]))
    total = account.get("core_percent")
    return (
        f"{total:.2f} % of a core per simulated second ({by_part})"
        if total is not None
        else "not measured"
    )


def _session(args: argparse.Namespace, config: MasterConfig) -> int:
    from flightsim.config.world_config import load_world, with_overrides
    from mav_master.stack.ports import Ports
    from mav_master.stack.session import SessionSpec, run_session

    # A bad goal, policy, radio fault, world, wind or object stops here, before any process
    # starts.
    n, e, d = config.mission.goal_ned_m(args.goal)
    goal = (n, e, -d)
    load_policy(args.policy, config.state.frame)
    faults = radio_fault_argv(args, "radio-")
    with_overrides(load_world(*filter(None, [args.world])), args.wind, args.object_kg)
    ardupilot = args.ardupilot
    if ardupilot is not None and not (ardupilot.is_file() and os.access(ardupilot, os.X_OK)):
        raise UserError(
            f"--ardupilot: {str(ardupilot) or '$ARDUCOPTER (unset)'} is no executable "
            "ArduCopter SITL binary (build one from ArduPilot's source: build/sitl/bin/arducopter)"
        )
    out = args.out or Path("runs") / time.strftime("session-%Y%m%d-%H%M%S")
    ports = Ports(args.instance)
    flown_by = f"ArduCopter {ardupilot}" if ardupilot else "flightsim's autopilot"
    print(
        f"session in {out}: SITL at {args.speedup:g}x ({flown_by}), "
        f"goal {goal[0]:g} N, {goal[1]:g} E"
    )
    print(
        f"watch live: mavproxy.py --master udpin:0.0.0.0:{ports.gcs_udp(0)} (drone 1), "
        f"{ports.gcs_udp(1)} (drone 2)"
    )
    signal.signal(signal.SIGTERM, _interrupt)  # stop the children as on Ctrl-C
    spec = SessionSpec(
        args.speedup, goal, args.policy, ports, args.wind, args.object_kg, faults,
        args.fault or [], ardupilot, args.world,
    )  # fmt: skip
    summary = run_session(out, spec, lambda line: print(line, flush=True))
    print("summary:")
    for key, value in summary.items():
        if key.startswith("cpu_") and isinstance(value, dict):
            value = _cpu_line(value)
        print(f"  {key:28s} {value:.3f}" if isinstance(value, float) else f"  {key:28s} {value}")
    print(f"run folder: {out} (summary.json, tracks.png, truth.csv, tlogs/)")
    if summary["outcome"] == "dropped":
        return ExitCode.DROPPED
    if args.fault:
        return ExitCode.ABORTED
    return ExitCode.DELIVERED if summary["success"] else ExitCode.MISSED


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
