"""``mav-master session``: the whole mission in one command.

It starts ``flightsim sitl``, ``mav-slave`` and ``mav-master fly`` as separate processes on
their usual ports, with a fresh signing key shared through an owner-only file; shows the
mission's progress; stops every process at the end, on Ctrl-C, or as soon as one of them
dies; and leaves a run folder with the tlogs, the truth log, ``summary.json`` and a picture.
"""

from __future__ import annotations

import json
import math
import os
import queue
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from flightsim.link import tcp_port, udp_port
from flightsim.plot import read_truth, truth_tracks
from flightsim.sim_params import fault_settings
from mav_common.cli import SITL_FAULT_DEFAULTS, FaultSpec
from mav_common.config import PARAMS_DIR
from mav_common.errors import UserError
from mav_common.plot import plot_tracks
from mav_master.cli import EXIT_DROPPED
from mav_master.stack import session_faults

STOP_WAIT_S = 20.0  # wall seconds a child gets to stop after SIGINT before it is killed
# After a fault, simulated seconds the session waits at most for both drones disarmed once
# the master has exited (a drone whose companion died lands by its own failsafe).
AFTER_FAULT_S = 90.0
FAULT_POLL_S = 0.005  # wall time between looks at the clock while a fault is still to make
RADIO_PORT = 14700  # the slave listens for the master here (mav-slave --listen)
CHANNEL_PORT = 14701  # the faulty radio channel's master side, when there is one


@dataclass(frozen=True)
class Ports:
    """Every port of a session, moved by 10 N in instance N, as the SITL's ``--instance``
    moves its own: sessions side by side do not meet."""

    instance: int = 0

    def autopilot(self, index: int) -> str:
        """Drone ``index``'s (from 0) autopilot, as a companion connects to it."""
        return f"tcp:127.0.0.1:{tcp_port(index, self.instance)}"

    def gcs_udp(self, index: int) -> int:
        return udp_port(index, self.instance)

    @property
    def radio(self) -> int:
        return RADIO_PORT + 10 * self.instance

    @property
    def channel(self) -> int:
        return CHANNEL_PORT + 10 * self.instance


# What the real firmware flies the world with (params/): a calibrated SITL quad, as the F450.
FIRMWARE_DEFAULTS = ("arducopter-sitl.parm", "f450-arducopter.parm")


def json_homes(banner: str) -> list[str]:
    """Each vehicle's ``--home`` from ``flightsim sitl --physics ardupilot-json``'s banner."""
    return [
        line.split("--home ", 1)[1].split()[0]
        for line in banner.splitlines()
        if line.startswith("vehicle ") and "--home " in line
    ]


def firmware_argv(binary: Path, ports: Ports, index: int, home: str, speedup: float) -> list[str]:
    """Drone ``index``'s (from 0) ArduCopter SITL on the world's JSON physics, from a wiped
    EEPROM: SERIAL0 its companion's port, SERIAL1 to the session's UDP port as flightsim's
    telemetry goes, SERIAL2 (TCP 5763 + 10 N) for a ground station."""
    defaults = ",".join(str(PARAMS_DIR / name) for name in FIRMWARE_DEFAULTS)
    return [
        str(binary.resolve()), "--model", "JSON:127.0.0.1", "-I", str(ports.instance + index),
        "--sysid", str(index + 1), "--defaults", defaults, "--home", home,
        "--speedup", f"{speedup:g}", "--wipe",
        "--serial1", f"udpclient:127.0.0.1:{ports.gcs_udp(index)}",
    ]  # fmt: skip


def firmware_gcs_url(ports: Ports, index: int) -> str:
    """Drone ``index``'s ArduCopter SITL's SERIAL2, where a ground station connects."""
    return f"tcp:127.0.0.1:{5763 + 10 * (ports.instance + index)}"


@dataclass
class Child:
    """One process of the stack, its output (stdout and stderr together) collected as it comes
    and copied into a log file."""

    name: str
    proc: subprocess.Popen
    output: list[str]
    _lines: queue.Queue[str]

    @classmethod
    def start(cls, name: str, module: str, args: list[str], log: Path | None = None) -> Child:
        """The Python module ``module`` of this interpreter, with ``args``."""
        return cls.run(name, [sys.executable, "-u", "-m", module, *args], log)

    @classmethod
    def run(
        cls, name: str, argv: list[str], log: Path | None = None, cwd: Path | None = None
    ) -> Child:
        """Any program, ``argv``, in ``cwd``."""
        try:
            proc = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd
            )
        except OSError as exc:
            raise UserError(f"cannot start {name} ({argv[0]}): {exc.strerror}") from None
        child = cls(name, proc, [], queue.Queue())

        def pump() -> None:
            with open(log or os.devnull, "w") as fh:
                for line in proc.stdout:
                    fh.write(line)
                    fh.flush()
                    child.output.append(line)
                    child._lines.put(line.rstrip("\n"))

        threading.Thread(target=pump, daemon=True).start()
        return child

    @property
    def text(self) -> str:
        return "".join(self.output)

    def next_line(self, timeout_s: float) -> str | None:
        """The next line of output, or None if none came within ``timeout_s`` (wall)."""
        try:
            return self._lines.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def wait_for(self, prefix: str, timeout_s: float) -> str:
        """The first new line that starts with ``prefix``; UserError if the process exits or
        ``timeout_s`` (wall) passes first."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            line = self.next_line(0.1)
            if line is not None and line.startswith(prefix):
                return line
            if line is None and self.finished:
                last = self.output[-1].strip() if self.output else "no output"
                raise UserError(f"{self.name} exited ({self.proc.returncode}): {last}")
        raise UserError(f"{self.name} printed no {prefix!r} within {timeout_s:g} s")

    @property
    def finished(self) -> bool:
        """The process has exited and every line of its output has been read."""
        return self.proc.poll() is not None and self._lines.empty()

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout_s)

    def stop(self, sig: int = signal.SIGINT) -> int:
        """Signal the process (if it still runs), wait for it, kill it if it will not stop."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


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
    ports: Ports = Ports(),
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
    summary = _summary(out_dir, goal, outcome, codes)
    if faults:
        summary["faults"] = [str(f) for f in faults]
        summary["faults_made"] = (plan.made if plan else []) + _sitl_faults_made(out_dir)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if (out_dir / "truth.csv").exists():
        plot_tracks(truth_tracks(out_dir / "truth.csv"), out_dir / "tracks.png", goal[:2])
    return summary


@dataclass
class FaultPlan:
    """The session's own faults, made at their simulated times (session_faults.py), and what
    it watches afterwards: both drones' armed state, from their UDP telemetry."""

    faults: list[FaultSpec]
    ports: Ports
    firmware: bool = False  # the drones are real ArduCopter SITLs (session --ardupilot)
    children: dict[str, Child] = field(default_factory=dict)
    made: list[str] = field(default_factory=list)
    killed: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.faults = sorted(self.faults, key=lambda f: f.at_s)
        # flightsim's world waits for a client that keeps pace; the firmware keeps its own.
        paced = [] if self.firmware else [self.ports.autopilot(i) for i in range(2)]
        self.clock = session_faults.Clock([self.ports.gcs_udp(i) for i in range(2)], paced)

    def _gcs_url(self, index: int) -> str:
        return firmware_gcs_url(self.ports, index) if self.firmware else self.ports.autopilot(index)

    def step(self, report: Callable[[str], None]) -> None:
        """Make the faults that are due. The world waits for the session while one is still
        to make, from the world's start (every drone has its companion by then) on."""
        clock = self.clock
        clock.poll()
        if self.faults and clock.time_s > 0.0:
            clock.keep_pace()
        while self.faults and clock.time_s >= self.faults[0].at_s:
            fault, at_s = self.faults.pop(0), clock.time_s
            if fault.kind in self.children:
                child = self.children[fault.kind]
                child.proc.kill()
                self.killed.add(child.name)
                what = f"{child.name} killed"
            elif fault.kind in SITL_FAULT_DEFAULTS:  # on the firmware: its SIM_ parameters
                settings = fault_settings(fault.kind, fault.value)
                url = self._gcs_url(fault.drone - 1)
                what = session_faults.set_params(url, fault.drone, settings, clock)
            else:
                url = self._gcs_url(fault.drone - 1)
                what = session_faults.ground_station(url, fault.drone, fault.kind, clock)
            line = f"t = {at_s:.1f} s: {fault.kind} on drone {fault.drone} ({what})"
            self.made.append(line)
            report(f"fault: {line}")
        if not self.faults:
            clock.stop_pacing()

    def both_disarmed(self) -> bool:
        return len(self.clock.armed) == 2 and not any(self.clock.armed.values())

    def settle(self, report: Callable[[str], None], sitl: Child) -> None:
        """Wait (AFTER_FAULT_S of simulated time at most, and while the SITL runs: its clock
        stops with it) until both drones are disarmed."""
        self.step(report)
        until_s = self.clock.time_s + AFTER_FAULT_S
        while not self.both_disarmed() and self.clock.time_s < until_s:
            if sitl.proc.poll() is not None:
                report(f"{sitl.name} exited ({sitl.proc.returncode}) before both drones disarmed")
                return
            time.sleep(0.05)
            self.step(report)
        if not self.both_disarmed():
            report(f"a drone is still armed {AFTER_FAULT_S:g} s (sim) after the master stopped")

    def close(self) -> None:
        self.clock.close()


def _sitl_faults_made(out_dir: Path) -> list[str]:
    prefix = "fault made: "
    return [line[len(prefix) :] for line in _lines(out_dir / "sitl.log") if line.startswith(prefix)]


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


def _summary(
    out_dir: Path, goal: tuple[float, ...], outcome: str, codes: dict[str, int]
) -> dict[str, object]:
    summary: dict[str, object] = {"outcome": outcome, "exit_codes": codes, "goal_ne_m": goal[:2]}
    master = _json(out_dir / "master.json")
    slave = _json(out_dir / "slave.json")
    truth_path = out_dir / "truth.csv"
    if truth_path.exists():
        t = read_truth(truth_path)
        flying = [i for i, a in enumerate(t["v1_armed"]) if a == 1.0]
        mid_n = [(a + b) / 2 for a, b in zip(t["v1_n_m"], t["v2_n_m"], strict=True)]
        mid_e = [(a + b) / 2 for a, b in zip(t["v1_e_m"], t["v2_e_m"], strict=True)]
        path = sum(
            math.dist((mid_n[i], mid_e[i]), (mid_n[i + 1], mid_e[i + 1]))
            for i in range(len(mid_n) - 1)
        )
        straight = math.dist((mid_n[0], mid_e[0]), goal[:2])
        carried = [
            i
            for i in range(len(mid_n))
            if t["payload_state"][i] == "attached" and -t["payload_d_m"][i] > 0.5
        ]
        swing = max(
            (
                math.hypot(t["payload_n_m"][i] - mid_n[i], t["payload_e_m"][i] - mid_e[i])
                for i in carried
            ),
            default=None,
        )
        miss = min(
            (
                math.hypot(t["payload_n_m"][i] - goal[0], t["payload_e_m"][i] - goal[1])
                for i in carried
            ),
            default=None,
        )
        summary.update(
            {
                "mission_time_s": (t["t_s"][flying[-1]] - t["t_s"][flying[0]]) if flying else None,
                "path_length_m": path,
                "straight_line_m": straight,
                # Straight line over path means something only for a path that got there.
                "path_efficiency": straight / path if path > 0 and outcome == "delivered" else None,
                "peak_object_swing_m": swing,
                "object_closest_to_goal_m": miss,
                "object_state": t["payload_state"][-1],  # attached, set down or dropped
            }
        )
    # The master cannot see the object; the truth log can: a drop is no delivery.
    summary["success"] = (
        outcome == "delivered"
        and bool(master and master.get("delivered"))
        and summary.get("object_state") != "dropped"
    )
    summary["cpu_per_decision_master_us"] = master.get("cpu_per_decision_us") if master else None
    summary["cpu_per_command_slave_us"] = slave.get("cpu_per_command_us") if slave else None
    # Each companion's CPU by part, per second of its autopilot's clock.
    summary["cpu_master"] = master.get("cpu") if master else None
    summary["cpu_slave"] = slave.get("cpu") if slave else None
    summary["radio_dropped"] = slave.get("dropped") if slave else None
    summary["radio_dropped_master"] = master.get("radio_dropped") if master else None
    summary["radio_channel"] = _json(out_dir / "radio.json")  # what a faulty channel did
    sitl_log = _lines(out_dir / "sitl.log")
    summary["sitl_links"] = [
        line for line in sitl_log if line.startswith("vehicle ") and "dropped" in line
    ]
    # The pace the SITL kept, and how long it waited for the companions (flightsim/pacing.py).
    summary["sitl_pace"] = next((line for line in sitl_log if line.startswith("pace: ")), None)
    summary["resends"] = master.get("resends") if master else None
    # A drone the master saw leave its control (mav_master/pair_failsafe.py): which, what, when.
    summary["pair_fault"] = master.get("fault") if master else None
    summary["firmware"] = master.get("firmware") if master else None  # ArduCopter's release
    return summary


def _json(path: Path) -> dict[str, object] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _lines(path: Path) -> list[str]:
    try:
        return path.read_text().splitlines()
    except OSError:
        return []
