"""Varied worlds (learner.toml's ``[randomize]``): each episode's wind, object, tether and GPS
drawn from its seed within the ranges, recorded, flown, and tabled by condition."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flightsim.config.world_config import load_world
from mav_master.cli import main
from mav_master.lab.env import MasterSlaveCarryEnv
from mav_master.lab.evaluate import evaluate
from mav_master.lab.learner_config import load_learner
from mav_master.lab.worlds import WorldDraw, draw, mass_band, wind_band, wind_relative
from mav_master.policy.policies import ScriptedPolicy


def _randomized(start: str = "airborne") -> object:
    config = load_learner().randomized()
    return dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, start=start))


def test_each_episodes_world_is_drawn_within_the_ranges_and_flown() -> None:
    config = _randomized()
    r, base = config.randomize, load_world()
    env = MasterSlaveCarryEnv(config)
    for seed in range(4):
        _, info = env.reset(seed=seed)
        world = WorldDraw(**info["world"])
        assert r.wind_speed_mps[0] <= world.wind_speed_mps <= r.wind_speed_mps[1]
        assert r.mass_kg[0] <= world.mass_kg <= r.mass_kg[1]
        low, high = (base.payload.tether_length_m * k for k in r.tether_length_scale)
        assert low <= world.tether_length_m <= high
        assert r.gps_noise_scale[0] <= world.gps_noise_scale <= r.gps_noise_scale[1]
        flown = env.world.config  # the world the episode flies is the drawn one
        assert math.hypot(*flown.wind.velocity_ne_mps) == pytest.approx(world.wind_speed_mps)
        assert flown.payload.mass_kg == world.mass_kg
        assert flown.wind.turbulence_w20_mps == world.turbulence_w20_mps
        assert flown.gps.pos_noise_m == pytest.approx(base.gps.pos_noise_m * world.gps_noise_scale)


def test_the_same_seed_draws_the_same_world_and_the_goal_is_drawn_as_without() -> None:
    drawn, still = MasterSlaveCarryEnv(_randomized()), MasterSlaveCarryEnv(_randomized())
    plain = MasterSlaveCarryEnv(_randomized().randomized(False))
    first = drawn.reset(seed=5)[1]
    again = still.reset(seed=5)[1]
    other = still.reset(seed=6)[1]
    assert first["world"] == again["world"] != other["world"]
    assert first["goal_ned_m"] == plain.reset(seed=5)[1]["goal_ned_m"]
    assert plain.reset(seed=5)[1]["world"] is None


def test_the_paper_scenario_never_draws_a_world() -> None:
    config = load_learner().randomized().with_scenario("paper")
    assert not config.randomize.enabled


def test_a_wind_from_where_the_pair_flies_to_is_a_head_wind() -> None:
    def wind_from(deg: float) -> WorldDraw:
        return WorldDraw(5.0, deg, 0.0, 0.4, 2.0, 1.0)

    assert wind_relative(wind_from(90.0), 80.0) == "head"
    assert wind_relative(wind_from(270.0), 80.0) == "tail"
    assert wind_relative(wind_from(0.0), 80.0) == "cross"
    assert wind_relative(wind_from(350.0), 10.0) == "head"
    # The air's velocity points away from where the wind blows from.
    n, e = wind_from(90.0).wind_ne_mps  # from the east: the air moves west
    assert e == pytest.approx(-5.0) and abs(n) < 1e-9
    assert [wind_band(s) for s in (0.0, 1.9, 2.0, 4.9, 8.0)] == [
        "0-2 m/s", "0-2 m/s", "2-5 m/s", "2-5 m/s", "5-8 m/s"
    ]  # fmt: skip
    assert [mass_band(m) for m in (0.2, 0.39, 0.4, 0.8)] == [
        "0.2-0.4 kg", "0.2-0.4 kg", "0.4-0.6 kg", "0.6-0.8 kg"
    ]  # fmt: skip


def test_every_range_is_drawn_across() -> None:
    config, base = load_learner().randomized(), load_world()
    rng = np.random.default_rng(0)
    draws = [draw(config.randomize, base, rng) for _ in range(400)]
    speeds = [d.wind_speed_mps for d in draws]
    assert min(speeds) < 0.5 and max(speeds) > 7.5
    froms = [d.wind_from_deg for d in draws]
    assert min(froms) < 20.0 and max(froms) > 340.0
    masses = [d.mass_kg for d in draws]
    assert min(masses) < 0.25 and max(masses) > 0.75


def test_the_condition_tables_add_up_to_the_totals_with_the_oracle_beside(tmp_path) -> None:
    report = evaluate(ScriptedPolicy(), 8, seed=3, config=_randomized())
    for table in ("by_wind_band", "by_wind_relative", "by_mass"):
        rows = report[table]
        assert sum(r["episodes"] for r in rows) == report["episodes"] == 8, table
        assert sum(r["successes"] for r in rows) == report["successes"], table
    assert report["episode_results"][0]["world"] is not None


def test_eval_randomize_prints_the_tables_and_plots_them(tmp_path, capsys) -> None:
    plot = tmp_path / "map.png"
    args = ["eval", "--policy", "scripted", "--episodes", "2", "--randomize", "--plot", str(plot)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "by wind speed:" in out and "by object mass:" in out and "oracle" in out
    assert (tmp_path / "map-conditions.png").stat().st_size > 10_000


def test_the_paper_scenario_refuses_randomize_in_one_sentence(capsys) -> None:
    for command in ("train", "eval"):
        assert main([command, "--randomize", "--scenario", "paper"]) == 2
        err = capsys.readouterr().err
        assert "--randomize: the paper's scenario flies world.toml's world" in err
        assert "Traceback" not in err
