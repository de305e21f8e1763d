"""The import rules of the architecture, each checked in a fresh interpreter.

Companion computers run next to a real flight controller: the slave never loads the simulator
or the learning stack, and the master's flight loads no simulator.
"""

from __future__ import annotations

import ast
import json
import re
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
    rc, modules, _ = _run(
        "import flightsim.cli, flightsim.sitl.sitl, flightsim.world.world\nrc = 0"
    )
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


ROOT = Path(mav_master.__file__).parents[1]
PACKAGES = ("flightsim", "mav_common", "mav_master", "mav_slave")
# Each package's layers, lowest first: a module imports none of a higher layer's. Folders are
# named by their path below the package; "" is the package's own top-level modules (and the
# layers not named sit with them). Folders of one rank are side by side: neither imports the
# other.
LAYERS = {
    "flightsim": [
        ("config",),
        ("physics",),
        ("autopilot",),
        ("world",),
        ("mavlink",),
        ("sitl",),
        ("",),
    ],
    "mav_master": [
        ("config.py",),
        ("estimation",),
        ("link", "policy"),
        ("mission",),
        ("",),
        ("lab", "stack"),
        ("cli.py",),  # the front door, which lists the lab's and the stack's commands too
    ],
}


def _modules() -> dict[str, Path]:
    """Every module of the project's packages, in every folder, by its dotted name."""
    modules = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at its top or inside a function: the project's by their
    dotted names (``from flightsim.world import world`` is ``flightsim.world.world``)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {
                f"{node.module}.{a.name}"
                for a in node.names
                if f"{node.module}.{a.name}" in MODULES
            }
    return names


def _graph() -> dict[str, set[str]]:
    """Which of the project's modules each imports (not counting the package's own
    ``__init__``, which every import of a module runs)."""
    graph = {}
    for name, path in MODULES.items():
        found = set()
        for imported in _imports(path):
            while imported and imported not in MODULES:
                imported = imported.rpartition(".")[0]
            if imported and imported != name and not name.startswith(imported + "."):
                found.add(imported)
        graph[name] = found
    return graph


def _rank(name: str) -> tuple[int, str] | None:
    """A module's layer in its package, and the folder (or file) that places it there; None
    for a package without layers."""
    package, _, rest = name.partition(".")
    layers = LAYERS.get(package)
    if layers is None:
        return None
    first = rest.partition(".")[0]
    place = first if (ROOT / package / first).is_dir() else f"{first}.py"
    for rank, members in enumerate(layers):
        if place in members:
            return rank, place
    return next(r for r, members in enumerate(layers) if "" in members), ""


def test_the_walk_sees_every_folder() -> None:
    """The rules below hold for modules in subfolders too: the walk finds them."""
    assert {
        "flightsim.physics.airframe",
        "mav_master.mission.mission",
        "mav_master.lab.env",
    } <= set(MODULES)
    assert len(MODULES) > 100


def test_no_module_imports_one_that_imports_it() -> None:
    """No import circle anywhere, however long."""
    graph, done, path = _graph(), set(), []

    def visit(name: str) -> None:
        if name in path:
            circle = path[path.index(name) :] + [name]
            raise AssertionError("an import circle: " + " -> ".join(circle))
        if name in done:
            return
        path.append(name)
        for imported in sorted(graph[name]):
            visit(imported)
        path.pop()
        done.add(name)

    for name in sorted(graph):
        visit(name)


def test_each_layer_imports_only_the_layers_below_it() -> None:
    """flightsim: config < physics < autopilot < world < mavlink < sitl < its command line;
    so the physics imports neither the autopilot nor MAVLink. mav_master: its config <
    estimation < link and policy (side by side) < mission < replay < the lab and the stack
    (side by side) < the command line."""
    graph = _graph()
    wrong = []
    for name, imported in graph.items():
        mine = _rank(name)
        for other in imported:
            theirs = _rank(other)
            if mine is None or theirs is None or name.split(".")[0] != other.split(".")[0]:
                continue
            if theirs[0] > mine[0] or (theirs[0] == mine[0] and theirs[1] != mine[1]):
                wrong.append(f"{name} imports {other}")
    assert not wrong, wrong


def test_the_companion_never_imports_the_lab_or_the_stack() -> None:
    """The flight code (mav_master outside its lab and stack) imports neither mav_master.lab
    nor mav_master.stack; only the command line's front door lists their commands."""
    companion = [
        (name, path)
        for name, path in MODULES.items()
        if name.startswith("mav_master")
        and not name.startswith(("mav_master.lab", "mav_master.stack"))
        and name != "mav_master.cli"
    ]
    assert len(companion) > 20
    for name, path in companion:
        outside = {
            m for m in _imports(path) if m.startswith(("mav_master.lab", "mav_master.stack"))
        }
        assert not outside, (name, outside)


def test_no_companion_module_imports_the_simulator() -> None:
    """Not at its top, nor inside a function: replay, the mission, the relay and what they
    share run where there is no simulator; and the slave imports nothing of the master."""
    companion = {
        name: path
        for name, path in MODULES.items()
        if name.startswith(("mav_common", "mav_slave", "mav_master"))
        and not name.startswith(("mav_master.lab", "mav_master.stack"))
    }
    assert {
        "mav_master.replay",
        "mav_master.mission.mission",
        "mav_slave.relay",
        "mav_common.plot",
    } <= set(companion)
    for name, path in companion.items():
        simulator = {m for m in _imports(path) if m == "flightsim" or m.startswith("flightsim.")}
        assert not simulator, (name, simulator)
        if name.startswith(("mav_slave", "mav_common")):
            assert not {m for m in _imports(path) if m.startswith("mav_master")}, name


def test_every_module_has_its_row_in_the_architecture() -> None:
    """docs/architecture.md's table of who owns what names every module by its path."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("## Who owns what", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`((?:flightsim|mav_common|mav_master|mav_slave)/[\w/]+\.py)`", table))
    modules = {
        str(path.relative_to(ROOT)) for path in MODULES.values() if path.name != "__init__.py"
    }
    assert modules - named == set(), "modules without a row"
    assert named - modules == set(), "rows of modules that are not there"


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
