"""The real processes of the stack for the integration tests, started as ``session`` starts
them (``mav_master.stack.children.Child``), on this test process's own ports."""

from __future__ import annotations

import os
import select
from pathlib import Path

from mav_master.stack.children import Child
from mav_master.stack.ports import Ports

SPEEDUP = 20.0
READY_S = 30.0  # wall seconds a process gets to say it is ready
# Each pytest-xdist worker flies on ports of its own: worker K is SITL instance 2K (one
# instance a vehicle, as ArduPilot's), so that workers can fly side by side.
INSTANCE = 2 * int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
PORTS = Ports(INSTANCE)


def sitl(workdir: Path, *extra: str, speedup: float = SPEEDUP) -> Child:
    """``flightsim sitl`` writing ``workdir/tlogs/`` and ``workdir/truth.csv``; ``--wait``
    among ``extra`` holds it until both companions (or clients) are connected."""
    args = ["sitl", "--speedup", str(speedup), "--tlog", str(workdir / "tlogs")]
    args += ["--truth-log", str(workdir / "truth.csv"), "--instance", str(INSTANCE), *extra]
    child = Child.start("flightsim sitl", "flightsim.cli", args)
    child.wait_for("running at", READY_S)
    return child


def slave(workdir: Path, key_file: Path) -> Child:
    args = ["--key-file", str(key_file), "--tlog", str(workdir / "tlogs")]
    args += ["--stats", str(workdir / "slave.json"), "--autopilot", PORTS.autopilot(1)]
    args += ["--listen", f"udpin:0.0.0.0:{PORTS.radio}"]
    child = Child.start("mav-slave", "mav_slave.cli", args)
    child.wait_for("mav-slave: relaying", READY_S)
    return child


def master_fly(workdir: Path, key_file: Path, *extra: str) -> Child:
    args = ["fly", "--policy", "scripted", "--key-file", str(key_file)]
    args += ["--autopilot", PORTS.autopilot(0), "--slave", f"udpout:127.0.0.1:{PORTS.radio}"]
    args += ["--tlog", str(workdir / "tlogs"), "--stats", str(workdir / "master.json"), *extra]
    return Child.start("mav-master fly", "mav_master.cli", args)


def make_key(workdir: Path) -> Path:
    key = workdir / "radio.key"
    key.write_text("00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n")
    key.chmod(0o600)
    return key


def still_running(pids: list[int], limit_s: float = READY_S) -> list[int]:
    """Of ``pids`` (any processes, not only this one's children), those that have not ended
    within ``limit_s``: each waited for on its own exit (a pidfd), never polled."""
    running = []
    for pid in pids:
        try:
            fd = os.pidfd_open(pid)
        except ProcessLookupError:
            continue  # gone already
        try:
            if not select.select([fd], [], [], limit_s)[0]:
                running.append(pid)
        finally:
            os.close(fd)
    return running
