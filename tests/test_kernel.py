"""The compiled kernel (flightsim/kernel.py): built by the install, the same flight as the
Python source, and never run once its source has changed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import flightsim
from flightsim import kernel
from flightsim.cli import main as flightsim_main

PURE = {**os.environ, kernel.PURE_PYTHON_ENV: "1"}


def _python(code: str, env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-W", "always", "-c", code],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_install_compiled_the_kernel() -> None:
    """`make` (the editable install) compiles every kernel module; the tests fly it."""
    if os.environ.get(kernel.PURE_PYTHON_ENV):
        pytest.skip(f"{kernel.PURE_PYTHON_ENV} is set: the tests fly the Python source")
    assert kernel.module_names() == [
        "flightsim.autopilot.autopilot",
        "flightsim.autopilot.control",
        "flightsim.autopilot.land_detector",
        "flightsim.physics.airframe",
        "flightsim.physics.contacts",
        "flightsim.physics.payload",
        "flightsim.physics.sensors",
        "flightsim.world.world",
    ]
    assert kernel.compiled(), "the kernel is not compiled: is a C compiler installed?"


@pytest.mark.skipif(not kernel.compiled(), reason="the kernel is not compiled here")
def test_the_python_source_flies_the_compiled_flight_bit_for_bit(tmp_path) -> None:
    """`flightsim demo` in a steady wind, compiled and as Python: the same truth log, byte for
    byte (libc's hypot, for one, differs from Python's in the last bit)."""
    args = ["demo", "--seed", "3", "--wind", "0,5"]
    assert flightsim_main([*args, "--out", str(tmp_path / "compiled")]) == 0
    code = (
        "from flightsim import kernel; from flightsim.cli import main; "
        "assert not kernel.compiled(); "
        f"raise SystemExit(main({[*args, '--out', str(tmp_path / 'python')]!r}))"
    )
    done = _python(code, PURE, tmp_path)
    assert done.returncode == 0, done.stderr
    compiled = (tmp_path / "compiled" / "truth.csv").read_bytes()
    assert compiled.count(b"\n") > 2000
    assert (tmp_path / "python" / "truth.csv").read_bytes() == compiled


@pytest.mark.skipif(not kernel.compiled(), reason="the kernel is not compiled here")
def test_a_kernel_whose_source_changed_runs_as_python_with_a_warning(tmp_path) -> None:
    """A copy of the package as built runs compiled; once one source is edited, every kernel
    module runs from its source, and the import says why."""
    shutil.copytree(Path(flightsim.__file__).parent, tmp_path / "flightsim")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    code = "import flightsim.world.world as w; print(w.__file__)"

    as_built = _python(code, env, tmp_path)
    assert as_built.returncode == 0, as_built.stderr
    assert as_built.stdout.startswith(str(tmp_path)) and ".so" in as_built.stdout
    assert "kernel" not in as_built.stderr

    with open(tmp_path / "flightsim" / "physics" / "payload.py", "a") as fh:
        fh.write("\n# edited\n")
    edited = _python(code, env, tmp_path)
    assert edited.returncode == 0, edited.stderr
    assert edited.stdout.strip() == str(tmp_path / "flightsim" / "world" / "world.py")
    assert "out of date or incomplete (physics/payload.py)" in edited.stderr
