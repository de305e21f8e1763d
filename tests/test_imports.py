"""The import rules of the architecture, each checked in a fresh interpreter.

Companion computers run next to a real flight controller: the slave never loads the simulator
or the learning stack, and the master's flight loads no simulator.
"""

from __future__ import annotations

import ast
import json
import socket
import subprocess
import sys
from pathlib import Path

from blocking import blocker
from shared_tlogs import GUIDED, needs_shared_tlogs

import mav_master

SIMULATOR_AND_LEARNING = ("jsbsim", "torch", "gymnasium", "matplotlib")


def _run(code: str, blocked: tuple[str, ...] = ()) -> tuple[int, set[str], str]:
    """Run ``code`` (which sets ``rc``) in a fresh interpreter: (rc, top-level modules, stderr)."""
    script = (
        blocker(blocked)
        + code
        + (
            "\nimport json, sys\n"
            "modules = sorted({m.split('.')[0] for m in sys.modules})\n"
            "print(json.dumps({'rc': rc, 'modules': modules}))"
        )
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return result["rc"], set(result["modules"]), done.stderr


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_flightsim_imports_neither_companion() -> None:
    """The simulator's command line stands alone."""
    rc, modules, _ = _run("import flightsim.cli, flightsim.sitl, flightsim.world\nrc = 0")
    assert rc == 0
    assert not modules & {"mav_master", "mav_slave"}, modules & {"mav_master", "mav_slave"}


def test_the_slave_runs_without_the_simulator_or_the_learning_stack(tmp_path) -> None:
    """With jsbsim, torch, gymnasium and matplotlib unimportable, mav-slave starts, checks its
    key and refuses a missing one with a sentence."""
    code = (
        "import mav_slave.cli, mav_slave.relay\n"
        f"rc = mav_slave.cli.main(['--key-file', {str(tmp_path / 'absent.key')!r}])\n"
    )
    rc, modules, err = _run(code, blocked=SIMULATOR_AND_LEARNING)
    assert rc == 2 and "absent.key" in err and "Traceback" not in err, err
    assert not modules & {*SIMULATOR_AND_LEARNING, "flightsim", "mav_master"}


def test_mav_master_fly_loads_no_torch_no_simulator_and_no_gymnasium(tmp_path) -> None:
    """``fly`` with the shipped policy, torch unimportable, gets as far as opening its
    autopilot link: the policy loaded, the whole flight path imported."""
    key = tmp_path / "radio.key"
    key.write_text("a passphrase")
    argv = ["fly", "--key-file", str(key), "--autopilot", f"tcp:127.0.0.1:{_closed_port()}"]
    code = f"import mav_master.cli\nrc = mav_master.cli.main({json.dumps(argv)})\n"
    rc, modules, err = _run(code, blocked=("torch", "jsbsim", "gymnasium"))
    assert rc == 2 and "cannot open the autopilot link" in err, err
    assert {"filterpy", "pymavlink"} <= modules
    assert not modules & {"torch", "jsbsim", "gymnasium", "flightsim"}


def test_keygen_and_map_load_no_torch(tmp_path) -> None:
    for argv in (
        ["keygen", str(tmp_path / "new.key")],
        ["map", "--action", "left", "--json"],
    ):
        rc, modules, err = _run(
            f"import mav_master.cli\nrc = mav_master.cli.main({json.dumps(argv)})\n",
            blocked=("torch", "jsbsim", "gymnasium"),
        )
        assert rc == 0, err
        assert not modules & {"torch", "jsbsim", "gymnasium", "matplotlib"}, argv


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at its top or inside a function."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_the_companion_never_imports_the_lab_or_the_stack() -> None:
    """The flight code (mav_master's own modules) imports neither mav_master.lab nor
    mav_master.stack; only the command line's front door lists their commands."""
    package = Path(mav_master.__file__).parent
    companion = [p for p in package.glob("*.py") if p.name != "cli.py"]
    assert len(companion) > 10
    for path in companion:
        outside = {
            m for m in _imports(path) if m.startswith(("mav_master.lab", "mav_master.stack"))
        }
        assert not outside, (path.name, outside)


def _companion_modules() -> list[Path]:
    """What flies on a companion computer: mav_common, mav_slave, and mav_master's own
    modules (not its lab, nor its stack of simulated processes)."""
    root = Path(mav_master.__file__).parents[1]
    return [
        *(root / "mav_common").glob("*.py"),
        *(root / "mav_slave").glob("*.py"),
        *(root / "mav_master").glob("*.py"),
    ]


def test_no_companion_module_imports_the_simulator() -> None:
    """Not at its top, nor inside a function: replay, the mission, the relay and what they
    share run where there is no simulator."""
    modules = _companion_modules()
    assert {"replay.py", "fly.py", "relay.py", "plot.py"} <= {p.name for p in modules}
    for path in modules:
        simulator = {m for m in _imports(path) if m == "flightsim" or m.startswith("flightsim.")}
        assert not simulator, (str(path), simulator)


@needs_shared_tlogs
def test_replay_runs_without_the_simulator(tmp_path) -> None:
    """``replay`` of a real tlog, with flightsim and jsbsim unimportable, writes its states
    and its picture."""
    argv = ["replay", str(GUIDED), "--out", str(tmp_path / "out")]
    code = f"import mav_master.cli\nrc = mav_master.cli.main({json.dumps(argv)})\n"
    rc, modules, err = _run(code, blocked=("flightsim", "jsbsim", "torch", "gymnasium"))
    assert rc == 0, err
    assert {p.name for p in (tmp_path / "out").iterdir()} >= {"states.csv", "trajectory.png"}
    assert not modules & {"flightsim", "jsbsim", "torch"}


def test_a_lab_command_without_torch_says_which_extra_to_install(tmp_path) -> None:
    argv = ["train", "--episodes", "1", "--out", str(tmp_path / "run")]
    rc, _, err = _run(
        f"import mav_master.cli\nrc = mav_master.cli.main({json.dumps(argv)})\n",
        blocked=("torch",),
    )
    assert rc == 2 and "pip install 'master-slave-carry[learn]'" in err, err
    assert "Traceback" not in err
