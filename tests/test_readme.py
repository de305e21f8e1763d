"""The README's commands run as it says: each names a command of this project, and every
option the README gives it is one that command takes."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
PROGRAMS = ("flightsim", "mav-master", "mav-slave")
MAX_LINES = 200


def _readme_commands() -> list[list[str]]:
    """Every line of the README's shell blocks that runs one of PROGRAMS, as its words."""
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", README.read_text(), re.S):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            if words and Path(words[0]).name in PROGRAMS:
                commands.append(words)
    return commands


def _help_argv(words: list[str]) -> list[str]:
    """The command, its subcommand (if any), and ``--help``."""
    program = str(Path(sys.executable).with_name(Path(words[0]).name))
    sub = [words[1]] if len(words) > 1 and not words[1].startswith("-") else []
    return [program, *sub, "--help"]


def test_the_readme_is_a_quick_start() -> None:
    assert len(README.read_text().splitlines()) <= MAX_LINES
    named = {" ".join([Path(w[0]).name, *_help_argv(w)[1:-1]]) for w in _readme_commands()}
    assert {"mav-master session", "flightsim sitl", "mav-master fly", "mav-slave"} <= named


@pytest.mark.parametrize("words", _readme_commands(), ids=lambda words: " ".join(words))
def test_each_command_in_the_readme_takes_the_options_it_is_given(words: list[str]) -> None:
    done = subprocess.run(_help_argv(words), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "usage:" in done.stdout
    for option in (w.split("=")[0] for w in words[1:] if w.startswith("--")):
        assert re.search(rf"{re.escape(option)}\b", done.stdout), (option, done.stdout)
