"""Parameter files for tests: a bundled TOML file with some of its values replaced."""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomli_w


def edited_toml(base: Path, changes: dict[str, dict[str, object]]) -> str:
    """``base`` with each ``changes[table][key]`` in place of its own, as TOML text. Every
    key changed must be one ``base`` has."""
    values = tomllib.loads(base.read_text())
    for table, new in changes.items():
        unknown = set(new) - set(values[table])
        assert not unknown, f"[{table}] has no {sorted(unknown)}"
        values[table].update(new)
    return tomli_w.dumps(values)


def write_toml(path: Path, changes: dict[str, dict[str, object]], base: Path) -> Path:
    path.write_text(edited_toml(base, changes))
    return path
