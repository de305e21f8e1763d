"""``mav-master session``: the whole mission in one command.

It starts ``flightsim sitl``, ``mav-slave`` and ``mav-master fly`` as separate processes on
their usual ports, with a fresh signing key shared through an owner-only file; shows the
mission's progress; stops every process at the end, on Ctrl-C, or as soon as one of them
dies; and leaves a run folder with the tlogs, the truth log, ``summary.json`` and a picture.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Callable
from pathlib import Path

from flightsim.plot import truth_tracks
from mav_common.cli import SITL_FAULT_DEFAULTS, FaultSpec
from mav_common.errors import UserError
from mav_common.plot import plot_tracks
from mav_master.cli import EXIT_DROPPED
from mav_master.stack import session_faults
from mav_master.stack.children import Child
from mav_master.stack.fault_plan import FaultPlan
from mav_master.stack.ports import Ports, firmware_argv, json_homes
from mav_master.stack.session_summary import sitl_faults_made, summarise

FAULT_POLL_S = 0.005  # wall time between looks at the clock while a fault is still to make
FIRST_PORTS = Ports()  # instance 0's: the SITL's defaults


def _write_key(path: Path) -> None:
    """32 fresh random bytes as hex, in a file only its owner can read (a previous run's key
    in the same folder is replaced, never reused)."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(secrets.token_hex(32) + "\n")


def run_session(
    out_dir: Path,
    speedup: float,
    goal: tuple[float, ...],
    policy: str,
    report: Callable[[str], None] = print,
    wind_ne_mps: tuple[float, float] | None = None,
    radio_faults: list[str] | None = None,
    ports: Ports = FIRST_PORTS,
    faults: list[FaultSpec] | None = None,
    object_kg: float | None = None,
    ardupilot: Path | None = None,
) -> dict[str, object]:
    """Fly the three processes (and, with ``radio_faults``, ``flightsim radio``'s arguments,
    the faulty radio channel between the companions) into ``out_dir``, on ``ports``, making
    ``faults`` (the SITL's, or the session's own: session_faults.py) on the way. With
    ``ardupilot``, an ArduCopter SITL binary, each drone is that firmware (its own folder in
    ``out_dir``) flying the world over ArduPilot's JSON physics interface."""
    out_dir.mkdir(parents=True, exist_ok=True)
    key = out_dir / "radio.key"
    _write_key(key)
    tlogs = out_dir / "tlogs"
    goal_arg = ",".join(f"{g:g}" for g in goal)
    children: list[Child] = []
    firmware: list[Child] = []  # with ``ardupilot``: each drone's ArduCopter
    outcome = "interrupted"
    if ardupilot is None:
        sitl_faults, own_faults = session_faults.split(faults or [], set(SITL_FAULT_DEFAULTS))
    else:  # the firmware makes them, by its SIM_ parameters, set by the session
        if any(f.kind == "tether-cut" for f in faults or []):
            raise UserError(
                "--fault tether-cut cuts flightsim's own object, which ArduCopter's SIM_ "
                "parameters cannot: fly it without --ardupilot"
            )
        sitl_faults, own_faults = [], list(faults or [])
    plan = FaultPlan(own_faults, ports, ardupilot is not None) if faults else None
    try:

        def launch(name: str, module: str, args: list[str], log: str, ready: str | None) -> Child:
            child = Child.start(name, module, args, out_dir / log)
            children.append(child)
            if ready is not None:
                child.wait_for(ready, 60.0)
            return child

        sitl_args = ["sitl"]
        if ardupilot is None:  # the firmware keeps its own pace, and its own tlogs
            sitl_args += ["--speedup", f"{speedup:g}", "--tlog", str(tlogs)]
        sitl_args += ["--truth-log", str(out_dir / "truth.csv")]
        sitl_args += ["--instance", str(ports.instance), *sitl_faults]
        if wind_ne_mps is not None:
            sitl_args += ["--wind", ",".join(f"{w:g}" for w in wind_ne_mps)]
        if object_kg is not None:
            sitl_args += ["--object-kg", f"{object_kg:g}"]
        if ardupilot is None:
            sitl_args += ["--wait"]
            sitl = launch("flightsim sitl", "flightsim.cli", sitl_args, "sitl.log", "running at")
        else:
            sitl_args += ["--physics", "ardupilot-json"]
            sitl = launch("flightsim sitl", "flightsim.cli", sitl_args, "sitl.log", "running in")
            for i, home in enumerate(json_homes(sitl.text)):
                folder = out_dir / f"arducopter{i + 1}"
                folder.mkdir(exist_ok=True)
                argv = firmware_argv(ardupilot, ports, i, home, speedup)
                firmware.append(Child.run(f"arducopter {i + 1}", argv, folder / "out.log", folder))
                children.append(firmware[-1])
        slave_args = ["--key-file", str(key), "--tlog", str(tlogs)]
        slave_args += ["--stats", str(out_dir / "slave.json")]
        slave_args += [
            "--autopilot",
            ports.autopilot(1),
            "--listen",
            f"udpin:0.0.0.0:{ports.radio}",
        ]
        slave = launch("mav-slave", "mav_slave.cli", slave_args, "slave.log", "mav-slave: relaying")
        master_args = ["fly", "--policy", policy, "--goal", goal_arg, "--key-file", str(key)]
        master_args += ["--autopilot", ports.autopilot(0)]
        radio_port = ports.radio
        if radio_faults:
            radio_args = ["radio", "--listen", str(ports.channel)]
            radio_args += ["--to", str(ports.radio)]
            radio_args += [*radio_faults, "--stats", str(out_dir / "radio.json")]
            launch("flightsim radio", "flightsim.cli", radio_args, "radio.log", "radio: relaying")
            radio_port = ports.channel
        master_args += ["--slave", f"udpout:127.0.0.1:{radio_port}"]
        master_args += ["--progress", "json"]
        master_args += ["--tlog", str(tlogs), "--stats", str(out_dir / "master.json")]
        master = launch("mav-master fly", "mav_master.cli", master_args, "master.log", None)
        if plan is not None:
            plan.children = {"master-dies": master, "slave-dies": slave}
        outcome = _follow(master, [sitl, slave, *firmware], report, plan)
    except KeyboardInterrupt:
        report("interrupted: stopping every process")
    finally:
        codes = {c.name: c.stop() for c in reversed(children)}
        if plan is not None:
            plan.close()
    summary = summarise(out_dir, goal, outcome, codes)
    if faults:
        summary["faults"] = [str(f) for f in faults]
        summary["faults_made"] = (plan.made if plan else []) + sitl_faults_made(out_dir)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if (out_dir / "truth.csv").exists():
        plot_tracks(truth_tracks(out_dir / "truth.csv"), out_dir / "tracks.png", goal[:2])
    return summary


def _follow(
    master: Child, others: list[Child], report: Callable[[str], None], plan: FaultPlan | None
) -> str:
    """Show the master's progress (its JSON lines) until it exits; stop early if another
    process dies (but for one the plan killed). ``others`` are the SITL, then the rest. With a
    plan, make its faults on the way, and wait for both drones disarmed at the end."""
    while True:
        if plan is not None:
            plan.step(report)
        for other in others:
            if other.proc.poll() is not None and (plan is None or other.name not in plan.killed):
                report(f"{other.name} died (exit {other.proc.returncode}): stopping the mission")
                return f"{other.name} died"
        # A fault still to make is watched for every few milliseconds of wall time.
        line = master.next_line(FAULT_POLL_S if plan is not None and plan.faults else 0.2)
        if line is None:
            if master.finished:
                if plan is not None:
                    plan.settle(report, others[0])
                codes = {0: "delivered", EXIT_DROPPED: "dropped"}
                return codes.get(master.proc.returncode, "aborted")
            continue
        try:
            progress = json.loads(line)
        except ValueError:
            report(line)  # not progress: a warning or an error, shown as it is
            continue
        if isinstance(progress, dict) and "phase" in progress:
            report(f"[{progress['phase']:11s}] {progress['text']}")
