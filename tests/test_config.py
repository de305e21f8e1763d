"""Bad parameter and world files stop the program with a sentence that names the problem."""

from __future__ import annotations

import pytest

from flightsim.cli import main
from flightsim.config.copter_params import DEFAULT_PARM, load_parm, parse_parm
from flightsim.config.world_config import DEFAULT_WORLD, load_world
from flightsim.physics.airframe import ModelError
from flightsim.world.world import World
from mav_common.errors import ConfigError


def _edited(tmp_path, source, old: str, new: str):
    """A copy of the bundled ``source`` file with ``old`` replaced by ``new`` once."""
    text = source.read_text()
    assert old in text
    path = tmp_path / source.name
    path.write_text(text.replace(old, new, 1))
    return path


def _parm_with(tmp_path, old: str, new: str):
    return _edited(tmp_path, DEFAULT_PARM, old, new)


def _world_with(tmp_path, old: str, new: str):
    return _edited(tmp_path, DEFAULT_WORLD, old, new)


def test_bundled_files_load() -> None:
    params = load_parm()
    assert params.GUID_TIMEOUT == 3.0  # DESIGN.md: GUID_TIMEOUT (3 s)
    assert load_world().payload.mass_kg == pytest.approx(0.4)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("GUID_TIMEOUT      3", "GUID_TIMOUT       3", "unknown parameter 'GUID_TIMOUT'"),
        ("ANGLE_MAX         2500", "ANGLE_MAX         lots", "'lots' is not a number"),
        ("ANGLE_MAX         2500", "ANGLE_MAX         nan", "not finite"),
        ("ANGLE_MAX         2500", "ANGLE_MAX", "expected 'NAME VALUE'"),
        ("ANGLE_MAX         2500", "ANGLE_MAX 2500\nANGLE_MAX 3000", "ANGLE_MAX is set twice"),
        ("LAND_SPEED        50", "", "missing parameter(s) LAND_SPEED"),
        (
            "BATT_FS_LOW_ACT   0",
            "BATT_FS_LOW_ACT   3",
            "BATT_FS_LOW_ACT = 3 is not supported: 0 (warn only), 1 (LAND), 2 (RTL)",
        ),
    ],
)
def test_bad_parameter_file_is_refused(tmp_path, old: str, new: str, message: str) -> None:
    path = _parm_with(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_parm(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_parameter_errors_name_the_line() -> None:
    with pytest.raises(ConfigError, match=r"^x\.parm:2: unknown parameter 'BOGUS'"):
        parse_parm("# comment\nBOGUS 1\n", "x.parm")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("mass_kg = 0.4", "mas_kg = 0.4", "unknown key 'mas_kg'"),
        ("mass_kg = 0.4", "", "missing key 'mass_kg'"),
        ("mass_kg = 0.4", 'mass_kg = "heavy"', "payload.mass_kg must be a number"),
        ("mass_kg = 0.4", "mass_kg = -1.0", "payload.mass_kg must be positive"),
        ("[gps]\nrate_hz = 5", "[gps]\nrate_hz = 7", "gps.rate_hz = 7 Hz does not divide"),
        ("[imu]\nrate_hz = 100", "[imu]\nrate_hz = 150", "imu.rate_hz = 150 Hz does not divide"),
        ("seed = 1 ", "seed = [1", "not valid TOML"),
        ("cells = 3 ", "cells = 0 ", "battery.cells lies within 1..14"),
    ],
)
def test_bad_world_file_is_refused(tmp_path, old: str, new: str, message: str) -> None:
    path = _world_with(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_world(path)
    assert message in str(err.value)


def test_autopilot_rate_must_divide_the_physics_rate(tmp_path) -> None:
    path = _parm_with(tmp_path, "SCHED_LOOP_RATE   100", "SCHED_LOOP_RATE   300")
    with pytest.raises(ConfigError, match="SCHED_LOOP_RATE = 300 Hz does not divide"):
        World(load_world(), load_parm(path))


def test_a_model_that_does_not_load_is_named(tmp_path) -> None:
    path = _world_with(tmp_path, 'model = "F450"', 'model = "NoSuchQuad"')
    with pytest.raises(ModelError, match="'NoSuchQuad'"):
        World(load_world(path), load_parm())


@pytest.mark.parametrize("which", ["params", "world", "model"])
def test_cli_reports_bad_input_without_a_traceback(tmp_path, capsys, which: str) -> None:
    args = ["bench", "--sim-seconds", "1"]
    if which == "params":
        args += ["--params", str(_parm_with(tmp_path, "LAND_SPEED        50", "LAND_SPEED x"))]
    elif which == "world":
        args += ["--world", str(tmp_path / "missing.toml")]
    else:
        args += ["--world", str(_world_with(tmp_path, 'model = "F450"', 'model = "F451"'))]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("flightsim: error: ")
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_jsbsim_is_silent(capfd) -> None:
    """Building the world prints nothing: JSBSim's console chatter is silenced."""
    World(load_world(), load_parm()).run(0.5)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
