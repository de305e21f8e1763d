"""Every subcommand refuses bad input with one sentence on stderr and exit status 2.

Missing, empty, garbage and truncated files; NaN, huge and malformed numbers; goals outside
the mission's limits. No traceback, and nothing starts.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from toml_edit import edited_toml

from flightsim.cli import main as flightsim_main
from mav_master.cli import main as master_main
from mav_master.config import DEFAULT_MASTER
from mav_master.lab.learner_config import DEFAULT_LEARNER
from mav_master.policy.policy_choice import SHIPPED_POLICY
from mav_slave.cli import main as slave_main

FILES: dict[str, bytes] = {
    "empty": b"",
    "garbage": bytes(range(256)) * 4,
    "text": b"root:x:0:0:root:/root:/bin/bash\n",
    "truncated.npz": SHIPPED_POLICY.read_bytes()[: SHIPPED_POLICY.stat().st_size // 2],
    "torch-form.pt": SHIPPED_POLICY.with_suffix(".pt").read_bytes(),  # and no .npz beside it
    "truncated.toml": b'[link]\nsysid = 1\ncompid = "',
    "key": b"a passphrase\n",
    "home-frame.toml": edited_toml(DEFAULT_MASTER, {"state": {"frame": "home"}}).encode(),
    "no-rounds.toml": edited_toml(DEFAULT_LEARNER, {"ddqn": {"round_episodes": 0}}).encode(),
}


@pytest.fixture
def files(tmp_path: Path) -> Path:
    for name, data in FILES.items():
        (tmp_path / name).write_bytes(data)
    return tmp_path


def _cases() -> list[tuple[str, Callable[[list[str]], int], list[str]]]:
    """(name, entry point, argv), where ``{d}`` in an argument is the folder of FILES."""
    m, f, s = master_main, flightsim_main, slave_main
    key = ["--key-file", "{d}/key"]
    return [
        # flightsim
        ("demo: missing parameters", f, ["demo", "--params", "{d}/missing.parm"]),
        ("demo: empty parameters", f, ["demo", "--params", "{d}/empty"]),
        ("demo: garbage world", f, ["demo", "--world", "{d}/garbage"]),
        ("demo: malformed seed", f, ["demo", "--seed", "1.5"]),
        ("sitl: NaN speed-up", f, ["sitl", "--speedup", "nan"]),
        ("sitl: zero speed-up", f, ["sitl", "--speedup", "0"]),
        ("sitl: malformed home", f, ["sitl", "--home", "north"]),
        ("sitl: truncated world", f, ["sitl", "--world", "{d}/truncated.toml"]),
        ("sitl: a tlog folder that is a file", f, ["sitl", "--tlog", "{d}/text"]),
        ("bench: NaN seconds", f, ["bench", "--sim-seconds", "nan"]),
        ("bench: huge seconds", f, ["bench", "--sim-seconds", "1e300"]),
        ("bench: text parameters", f, ["bench", "--params", "{d}/garbage"]),
        ("bench: malformed wind", f, ["bench", "--wind", "west"]),
        ("sitl: NaN wind", f, ["sitl", "--wind", "nan,0"]),
        ("demo: hurricane", f, ["demo", "--wind", "0,60"]),
        # mav-master
        ("master: truncated params", m, ["--params", "{d}/truncated.toml", "keygen", "{d}/k"]),
        ("map: NaN heading", m, ["map", "--action", "left", "--heading-deg", "nan"]),
        ("map: unknown action", m, ["map", "--action", "backward"]),
        ("fly: missing key", m, ["fly", "--key-file", "{d}/missing.key"]),
        ("fly: empty key", m, ["fly", "--key-file", "{d}/empty"]),
        ("fly: text policy", m, ["fly", *key, "--policy", "{d}/text"]),
        ("fly: truncated policy", m, ["fly", *key, "--policy", "{d}/truncated.npz"]),
        ("fly: a .pt without its flight form", m, ["fly", *key, "--policy", "{d}/torch-form.pt"]),
        ("fly: NaN goal", m, ["fly", *key, "--goal", "nan,0"]),
        ("fly: goal out of reach", m, ["fly", *key, "--goal", "1e9,0"]),
        ("fly: goal underground", m, ["fly", *key, "--goal", "5,5,-3"]),
        ("fly: malformed goal", m, ["fly", *key, "--goal", "1,2,3,4"]),
        ("fly: policy of another frame", m, ["--params", "{d}/home-frame.toml", "fly", *key]),
        ("train: garbage config", m, ["train", "--config", "{d}/garbage", "--out", "{d}/run"]),
        ("train: no episodes", m, ["train", "--episodes", "0", "--out", "{d}/run"]),
        ("train: nothing to resume", m, ["train", "--resume", "--out", "{d}/none"]),
        ("train: no workers", m, ["train", "--workers", "0", "--out", "{d}/run"]),
        ("train: rounds of none", m, ["train", "--config", "{d}/no-rounds.toml"]),
        ("train: unknown scenario", m, ["train", "--scenario", "moon", "--out", "{d}/run"]),
        ("eval: text policy", m, ["eval", "--policy", "{d}/text"]),
        ("eval: empty policy", m, ["eval", "--policy", "{d}/empty"]),
        ("eval: truncated policy", m, ["eval", "--policy", "{d}/truncated.npz"]),
        ("export: text policy", m, ["export", "{d}/text"]),
        ("export: missing policy", m, ["export", "{d}/missing.pt"]),
        ("export: not to an .npz", m, ["export", "{d}/torch-form.pt", "--out", "{d}/x.pt"]),
        ("eval: missing policy", m, ["eval", "--policy", "{d}/missing.pt"]),
        ("eval: negative episodes", m, ["eval", "--episodes", "-3"]),
        ("eval: goal out of reach", m, ["eval", "--goal", "1e9,0"]),
        ("eval: policy of another frame", m, ["eval", "--scenario", "paper"]),
        ("eval: wind of three parts", m, ["eval", "--wind", "1,2,3"]),
        ("session: hurricane", m, ["session", "--wind", "60,0"]),
        ("eval: unwritable plot", m, ["eval", "--episodes", "1", "--plot", "{d}/key/map.png"]),
        ("session: NaN speed-up", m, ["session", "--speedup", "nan"]),
        ("session: goal out of reach", m, ["session", "--goal", "1e9,0"]),
        ("session: garbage policy", m, ["session", "--policy", "{d}/garbage"]),
        ("session: no firmware binary", m, ["session", "--ardupilot", "{d}/missing"]),
        ("session: firmware not a program", m, ["session", "--ardupilot", "{d}/garbage"]),
        ("compare: no seeds", m, ["compare", "--seeds", "0"]),
        ("compare: missing config", m, ["compare", "--config", "{d}/missing.toml"]),
        ("replay: missing log", m, ["replay", "{d}/missing.tlog", "--out", "{d}/r"]),
        ("replay: empty log", m, ["replay", "{d}/empty", "--out", "{d}/r"]),
        ("replay: garbage log", m, ["replay", "{d}/garbage", "--out", "{d}/r"]),
        ("replay: goal out of reach", m, ["replay", "{d}/empty", "--goal", "0,1e9"]),
        ("replay: garbage policy", m, ["replay", "{d}/empty", "--policy", "{d}/garbage"]),
        ("keygen: key exists", m, ["keygen", "{d}/key"]),
        ("keygen: unwritable place", m, ["keygen", "{d}/key/inside"]),
        # mav-slave
        ("slave: missing key", s, ["--key-file", "{d}/missing.key"]),
        ("slave: empty key", s, ["--key-file", "{d}/empty"]),
        ("slave: garbage params", s, [*key, "--params", "{d}/garbage"]),
        ("slave: truncated params", s, [*key, "--params", "{d}/truncated.toml"]),
    ]


CASES = _cases()


@pytest.mark.parametrize(("name", "main", "argv"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_sentence_and_exit_2(name, main, argv, files, capsys) -> None:
    argv = [a.format(d=files) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == 2, (code, captured.err)
    assert len(lines) == 1 and "error: " in lines[0], captured.err
    assert "Traceback" not in captured.err + captured.out
    assert not (files / "run").exists() and not (files / "r" / "states.csv").exists()
