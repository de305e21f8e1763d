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
from dataclasses import dataclass, field
from pathlib import Path

from flightsim.world.truth_log import truth_tracks
from mav_common.cli import SITL_FAULT_DEFAULTS, FaultSpec
from mav_common.errors import UserError
from mav_common.plot import plot_tracks
from mav_master.mission.outcome import ExitCode
from mav_master.stack import session_faults
from mav_master.stack.children import Child
from mav_master.stack.fault_plan import FaultPlan
from mav_master.stack.ports import Ports, firmware_argv, json_homes
from mav_master.stack.session_summary import sitl_faults_made, summarise

READY_S = 60.0  # wall seconds a child gets to say it is ready
FAULT_POLL_S = 0.005  # wall time between looks at the clock while a fault is still to make
FIRST_PORTS = Ports()  # instance 0's: the SITL's defaults


def _write_key(path: Path) -> None:
    """32 fresh random bytes as hex, in a file only its owner can read (a previous run's key
    in the same folder is replaced, never reused)."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(secrets.token_hex(32) + "\n")


@dataclass(frozen=True)
class SessionSpec:
    """What a session flies: the goal and the policy, at a speed-up, on ``ports``; the world's
    wind and object, if other than world.toml's; ``radio_faults`` (``flightsim radio``'s
    arguments) for a faulty channel between the companions; ``faults`` to make on the way
    (the SITL's, or the session's own: session_faults.py); with ``ardupilot``, an ArduCopter
    SITL binary, each drone that firmware flying the world over ArduPilot's JSON physics;
    ``world``, the world TOML file the SITL reads, if not the bundled one."""

    speedup: float
    goal: tuple[float, ...]
    policy: str
    ports: Ports = FIRST_PORTS
    wind_ne_mps: tuple[float, float] | None = None
    object_kg: float | None = None
    radio_faults: list[str] = field(default_factory=list)
    faults: list[FaultSpec] = field(default_factory=list)
    ardupilot: Path | None = None
    world: Path | None = None  # the world TOML file, if not the bundled one


def run_session(
    out_dir: Path, spec: SessionSpec, report: Callable[[str], None] = print
) -> dict[str, object]:
    """Fly the three processes of ``spec`` into ``out_dir``; its summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    key = out_dir / "radio.key"
    _write_key(key)
    if spec.ardupilot is None:
        sitl_faults, own_faults = session_faults.split(spec.faults, set(SITL_FAULT_DEFAULTS))
    else:  # the firmware makes them, by its SIM_ parameters, set by the session
        if any(f.kind == "tether-cut" for f in spec.faults):
            raise UserError(
                "--fault tether-cut cuts flightsim's own object, which ArduCopter's SIM_ "
                "parameters cannot: fly it without --ardupilot"
            )
        sitl_faults, own_faults = [], list(spec.faults)
    plan = FaultPlan(own_faults, spec.ports, spec.ardupilot is not None) if spec.faults else None
    launcher = _Launcher(out_dir)
    outcome = "interrupted"
    try:
        sitl = launcher.sitl(spec, sitl_faults)
        firmware = launcher.firmware(spec, sitl) if spec.ardupilot is not None else []
        slave = launcher.launch(
            "mav-slave", "mav_slave.cli", _slave_args(out_dir, key, spec.ports), "slave.log",
            "mav-slave: relaying",
        )  # fmt: skip
        radio_port = spec.ports.radio
        if spec.radio_faults:
            launcher.radio(spec)
            radio_port = spec.ports.channel
        master_args = _master_args(out_dir, key, spec, radio_port)
        master = launcher.launch("mav-master fly", "mav_master.cli", master_args, "master.log")
        if plan is not None:
            plan.children = {"master-dies": master, "slave-dies": slave}
        outcome = _follow(master, [sitl, slave, *firmware], report, plan)
    except KeyboardInterrupt:
        report("interrupted: stopping every process")
    finally:
        codes = launcher.stop_all()
        if plan is not None:
            plan.close()
    summary = summarise(out_dir, spec.goal, outcome, codes)
    if spec.faults:
        summary["faults"] = [str(f) for f in spec.faults]
        summary["faults_made"] = (plan.made if plan else []) + sitl_faults_made(out_dir)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if (out_dir / "truth.csv").exists():
        plot_tracks(truth_tracks(out_dir / "truth.csv"), out_dir / "tracks.png", spec.goal[:2])
    return summary


class _Launcher:
    """The session's children, started into ``out_dir`` (each with its log), and stopped in
    the reverse order."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.children: list[Child] = []

    def launch(
        self, name: str, module: str, args: list[str], log: str, ready: str | None = None
    ) -> Child:
        child = Child.start(name, module, args, self.out_dir / log)
        self.children.append(child)
        if ready is not None:
            child.wait_for(ready, READY_S)
        return child

    def sitl(self, spec: SessionSpec, faults: list[str]) -> Child:
        args = ["sitl"]
        if spec.ardupilot is None:  # the firmware keeps its own pace, and its own tlogs
            args += ["--speedup", f"{spec.speedup:g}", "--tlog", str(self.out_dir / "tlogs")]
        args += ["--truth-log", str(self.out_dir / "truth.csv")]
        args += ["--instance", str(spec.ports.instance), *faults]
        if spec.world is not None:
            args += ["--world", str(spec.world)]
        if spec.wind_ne_mps is not None:
            args += ["--wind", ",".join(f"{w:g}" for w in spec.wind_ne_mps)]
        if spec.object_kg is not None:
            args += ["--object-kg", f"{spec.object_kg:g}"]
        if spec.ardupilot is None:
            args += ["--wait"]
            return self.launch("flightsim sitl", "flightsim.cli", args, "sitl.log", "running at")
        args += ["--physics", "ardupilot-json"]
        return self.launch("flightsim sitl", "flightsim.cli", args, "sitl.log", "running in")

    def firmware(self, spec: SessionSpec, sitl: Child) -> list[Child]:
        """Each drone's ArduCopter, in its own folder, on the homes the world says."""
        started = []
        for i, home in enumerate(json_homes(sitl.text)):
            folder = self.out_dir / f"arducopter{i + 1}"
            folder.mkdir(exist_ok=True)
            argv = firmware_argv(spec.ardupilot, spec.ports, i, home, spec.speedup)
            started.append(Child.run(f"arducopter {i + 1}", argv, folder / "out.log", folder))
        self.children += started
        return started

    def radio(self, spec: SessionSpec) -> Child:
        args = ["radio", "--listen", str(spec.ports.channel), "--to", str(spec.ports.radio)]
        args += [*spec.radio_faults, "--stats", str(self.out_dir / "radio.json")]
        return self.launch("flightsim radio", "flightsim.cli", args, "radio.log", "radio: relaying")

    def stop_all(self) -> dict[str, int]:
        return {c.name: c.stop() for c in reversed(self.children)}


def _slave_args(out_dir: Path, key: Path, ports: Ports) -> list[str]:
    args = ["--key-file", str(key), "--tlog", str(out_dir / "tlogs")]
    args += ["--stats", str(out_dir / "slave.json")]
    return [*args, "--autopilot", ports.autopilot(1), "--listen", f"udpin:0.0.0.0:{ports.radio}"]


def _master_args(out_dir: Path, key: Path, spec: SessionSpec, radio_port: int) -> list[str]:
    goal = ",".join(f"{g:g}" for g in spec.goal)
    args = ["fly", "--policy", spec.policy, "--goal", goal, "--key-file", str(key)]
    args += ["--autopilot", spec.ports.autopilot(0)]
    args += ["--slave", f"udpout:127.0.0.1:{radio_port}", "--progress", "json"]
    return [*args, "--tlog", str(out_dir / "tlogs"), "--stats", str(out_dir / "master.json")]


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
                codes = {ExitCode.DELIVERED: "delivered", ExitCode.DROPPED: "dropped"}
                return codes.get(master.proc.returncode, "aborted")
            continue
        try:
            progress = json.loads(line)
        except ValueError:
            report(line)  # not progress: a warning or an error, shown as it is
            continue
        if isinstance(progress, dict) and "phase" in progress:
            report(f"[{progress['phase']:11s}] {progress['text']}")
