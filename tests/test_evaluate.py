"""``eval``: its band and sector tables, the oracle's ratio, and the success map."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from mav_master.cli import main
from mav_master.lab.evaluate import EpisodeResult, evaluate, sector_of, time_vs_oracle
from mav_master.lab.learner_config import load_learner
from mav_master.policy.policies import ScriptedPolicy


def _airborne() -> object:
    config = load_learner()
    return dataclasses.replace(
        config, scenario=dataclasses.replace(config.scenario, start="airborne")
    )


def test_the_band_and_sector_tables_add_up_to_the_totals() -> None:
    report = evaluate(ScriptedPolicy(), 12, seed=4, config=_airborne())
    for table in ("by_band", "by_sector"):
        rows = report[table]
        assert sum(r["episodes"] for r in rows) == report["episodes"] == 12, table
        assert sum(r["successes"] for r in rows) == report["successes"], table
        outcomes: dict[str, int] = {}
        for row in rows:
            for outcome, n in row["outcomes"].items():
                outcomes[outcome] = outcomes.get(outcome, 0) + n
        assert outcomes == report["outcomes"], table
    assert len(report["by_sector"]) > 3  # the goals come from all round
    bands = [r["band"] for r in report["by_band"]]
    assert set(bands) <= {"5-10 m", "10-15 m", "15-20 m", "20-25 m", "25-30 m", "30-35 m"}
    for e in report["episode_results"]:
        assert 5.0 <= e["distance_m"] <= 35.0 and -180.0 <= e["bearing_deg"] <= 180.0


@pytest.mark.parametrize(
    ("bearing_deg", "sector"),
    [(0.0, 0.0), (22.0, 0.0), (-22.0, 0.0), (23.0, 45.0), (-100.0, -90.0), (179.0, 180.0),
     (-179.0, 180.0), (-158.0, 180.0), (-157.0, -135.0)],
)  # fmt: skip
def test_a_bearing_falls_in_the_45_degree_sector_around_it(
    bearing_deg: float, sector: float
) -> None:
    assert sector_of(bearing_deg) == sector


def _result(seed: int, outcome: str, time_s: float) -> EpisodeResult:
    return EpisodeResult(seed, 10.0, 0.0, outcome, time_s, 1.0, 0.1, 0.2, False, False)


def test_the_time_against_the_oracle_counts_only_the_seeds_both_delivered() -> None:
    policy = [_result(0, "goal", 12.0), _result(1, "timeout", 80.0), _result(2, "goal", 30.0)]
    oracle = [_result(0, "goal", 10.0), _result(1, "goal", 20.0), _result(2, "timeout", 80.0)]
    assert time_vs_oracle(policy, oracle) == pytest.approx(1.2)
    assert math.isnan(time_vs_oracle(policy[1:2], oracle[2:3]))


def test_eval_prints_json_tables_and_draws_the_polar_map(tmp_path, capsys) -> None:  # noqa: ANN001
    png = tmp_path / "map.png"
    assert main(["eval", "--policy", "scripted", "--episodes", "3", "--seed", "9", "--json",
                 "--plot", str(png)]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert {"by_band", "by_sector", "episode_results"} <= set(report)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_a_goal_behind_home_is_a_value_not_an_unknown_option(capsys) -> None:  # noqa: ANN001
    """``--goal -26,-15`` (south-west of home) reads as the goal, as a lone -26 would."""
    args = ["eval", "--policy", "scripted", "--episodes", "1", "--goal", "-6,-2", "--json"]
    assert main(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["episode_results"][0]["distance_m"] == pytest.approx(math.hypot(6, 2))
