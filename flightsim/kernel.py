"""The compiled kernel: the modules of the physics step, compiled by Cython from the same
Python source that runs without it.

Each module with a ``.pxd`` beside it, in any of flightsim's folders (``world.world``,
``physics.airframe``, ``physics.payload``, ``physics.contacts``, ``physics.sensors``,
``autopilot.autopilot``, ``autopilot.control``, ``autopilot.land_detector``), is compiled
when the package is installed with a C compiler at hand; its ``.pxd`` only declares C
types. The build records a digest of each compiled source in ``kernel.json``. The compiled
modules are used together or not at all (they share C types):

- all of them, when each is compiled from the source beside it;
- the Python source of every one, when ``FLIGHTSIM_PURE_PYTHON=1`` is set, when none is
  compiled, or, with a warning, when any source has changed since it was compiled.

The flight is the same either way, bit for bit; the Python runs about 1.8 times slower.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from pathlib import Path
from types import ModuleType

PACKAGE_DIR = Path(__file__).resolve().parent
RECORD = PACKAGE_DIR / "kernel.json"
PURE_PYTHON_ENV = "FLIGHTSIM_PURE_PYTHON"


def module_names() -> list[str]:
    """The kernel's modules, dotted (``flightsim.world.world``): those with C types declared
    beside them, in any of flightsim's folders."""
    return sorted(
        ".".join(("flightsim", *p.relative_to(PACKAGE_DIR).with_suffix("").parts))
        for p in PACKAGE_DIR.rglob("*.pxd")
    )


def module_path(name: str, suffix: str) -> Path:
    """A kernel module's file with the given suffix: ``flightsim.world.world``, ``.py`` is
    ``flightsim/world/world.py``."""
    *folders, stem = name.split(".")[1:]
    return PACKAGE_DIR.joinpath(*folders, f"{stem}{suffix}")


def source_digest(name: str) -> str:
    """The digest the build records for a module: its source and its C types together."""
    digest = hashlib.sha256()
    for suffix in (".py", ".pxd"):
        digest.update(module_path(name, suffix).read_bytes())
    return digest.hexdigest()


def _compiled_file(name: str) -> Path | None:
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = module_path(name, suffix)
        if path.is_file():
            return path
    return None


def _stale(names: list[str]) -> list[str]:
    """The modules whose compiled file is missing or was built from another source."""
    try:
        recorded = json.loads(RECORD.read_text())["modules"]
    except (OSError, ValueError, KeyError, TypeError):
        recorded = {}
    return [n for n in names if _compiled_file(n) is None or recorded.get(n) != source_digest(n)]


class _PythonSource(importlib.abc.MetaPathFinder):
    """Imports the kernel's modules from their ``.py``, ahead of the compiled files."""

    def __init__(self, names: list[str]) -> None:
        self._names = frozenset(names)

    def find_spec(
        self, fullname: str, path: object = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self._names:
            return None
        return importlib.util.spec_from_file_location(fullname, module_path(fullname, ".py"))


def choose() -> None:
    """Run the kernel compiled or as Python (see the module's docstring); called once, on the
    package's import, before any kernel module is imported."""
    names = module_names()
    if os.environ.get(PURE_PYTHON_ENV, "") not in ("", "0"):
        sys.meta_path.insert(0, _PythonSource(names))
        return
    stale = _stale(names)
    if not stale:
        return
    if len(stale) < len(names) or RECORD.is_file():
        changed = ", ".join(str(module_path(n, ".py").relative_to(PACKAGE_DIR)) for n in stale)
        warnings.warn(
            f"flightsim's compiled kernel is out of date or incomplete ({changed}): running "
            "it as Python, slower, until it is rebuilt by `make` or `pip install -e .`",
            RuntimeWarning,
            stacklevel=2,
        )
    sys.meta_path.insert(0, _PythonSource(names))


def compiled() -> bool:
    """Whether the kernel's modules, as imported, are the compiled ones."""
    import flightsim.world.world

    return not flightsim.world.world.__file__.endswith(".py")


def name() -> str:
    """``compiled`` or ``python``: which kernel runs, as ``flightsim bench`` reports it."""
    return "compiled" if compiled() else "python"
