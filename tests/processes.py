"""The real processes of the stack for the integration tests, started as ``session`` starts
them (``mav_master.session.Child``)."""

from __future__ import annotations

from pathlib import Path

from mav_master.session import Child

SPEEDUP = 20.0
READY_S = 30.0  # wall seconds a process gets to say it is ready


def sitl(workdir: Path, *extra: str, speedup: float = SPEEDUP) -> Child:
    """``flightsim sitl`` writing ``workdir/tlogs/`` and ``workdir/truth.csv``."""
    args = ["sitl", "--speedup", str(speedup), "--tlog", str(workdir / "tlogs")]
    args += ["--truth-log", str(workdir / "truth.csv"), *extra]
    child = Child.start("flightsim sitl", "flightsim.cli", args)
    child.wait_for("running at", READY_S)
    return child


def slave(workdir: Path, key_file: Path) -> Child:
    args = ["--key-file", str(key_file), "--tlog", str(workdir / "tlogs")]
    args += ["--stats", str(workdir / "slave.json")]
    child = Child.start("mav-slave", "mav_slave.cli", args)
    child.wait_for("mav-slave: relaying", READY_S)
    return child


def master_fly(workdir: Path, key_file: Path, *extra: str) -> Child:
    args = ["fly", "--policy", "scripted", "--key-file", str(key_file)]
    args += ["--tlog", str(workdir / "tlogs"), "--stats", str(workdir / "master.json"), *extra]
    return Child.start("mav-master fly", "mav_master.cli", args)


def make_key(workdir: Path) -> Path:
    key = workdir / "radio.key"
    key.write_text("00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n")
    key.chmod(0o600)
    return key
