"""mav-master study: each planned run trained once into its own file, a killed study going on
where it stopped, foreign files refused, and the plan's measures and decision rule."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from toml_edit import write_toml

from mav_master.cli import main
from mav_master.lab.study import run_file
from mav_master.lab.study_plan import DEFAULT_PLAN, load_plan
from mav_master.lab.study_stats import MEASURES, decide, largest_fall, run_measures

LEARNERS = ["master-plain", "independent-own-plain"]
TINY_PLAN = {
    "study": {
        "learners": LEARNERS,
        "seeds": 2,
        "episodes": 3,
        "eval_episodes": 2,
        "bootstrap_resamples": 200,
    }
}


def _args(plan: Path, config: Path, tmp_path: Path) -> list[str]:
    return [
        "study",
        "--plan",
        str(plan),
        "--config",
        str(config),
        "--dir",
        str(tmp_path / "study"),
        "--work",
        str(tmp_path / "work"),
        "--out",
        str(tmp_path / "report"),
        "--workers",
        "1",
        "--nice",
        str(os.nice(0)),
    ]


def _files(tmp_path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((tmp_path / "study").glob("*.json"))}


@pytest.mark.slow(minutes=2)
def test_a_killed_study_goes_on_where_it_stopped_and_trains_each_run_once(
    tiny_config, tmp_path, capsys
) -> None:
    plan = write_toml(tmp_path / "plan.toml", TINY_PLAN, DEFAULT_PLAN)
    args = _args(plan, tiny_config, tmp_path)
    code = f"from mav_master.cli import main; raise SystemExit(main({args!r}))"
    study = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        for line in study.stdout:
            if re.search(r" seed \d+ finished in ", line):  # the first run has landed: kill it
                break
    finally:
        os.killpg(study.pid, signal.SIGKILL)
        study.wait(timeout=60)
    kept = _files(tmp_path)
    assert 1 <= len(kept) < 4, kept.keys()

    assert main(args) == 0
    out = capsys.readouterr().out
    assert f"study: {len(kept)} of 4 runs finished" in out
    assert f"training {4 - len(kept)} on 1 workers" in out
    files = _files(tmp_path)
    expected = {run_file(Path(), n, s).name for n in LEARNERS for s in (0, 1)}
    assert set(files) == expected
    assert {name: files[name] for name in kept} == kept  # never trained again
    for name, content in files.items():
        run = json.loads(content)
        assert run_file(Path(), run["variant"], run["seed"]).name == name
        assert (run["episodes"], run["eval_seed"], run["eval_episodes"]) == (
            3,
            1000 + run["seed"],
            2,
        )
        assert len(run["moving_success"]) == len(run["returns"]) == 3

    assert main(args) == 0  # all done: nothing trained, the report from the files alone
    assert "4 of 4 runs finished in" in capsys.readouterr().out
    assert _files(tmp_path) == files
    summary = json.loads((tmp_path / "report" / "study.json").read_text())
    assert (summary["runs"], summary["of"]) == (4, 4)
    [contrast] = summary["contrasts"]
    assert (contrast["first"], contrast["second"], contrast["seeds"]) == (*LEARNERS, [0, 1])
    assert set(contrast["measures"]) == {m.key for m in MEASURES}
    assert (tmp_path / "report" / "study-curves.png").read_bytes()[:4] == b"\x89PNG"
    table = (tmp_path / "report" / "study-table.md").read_text()
    assert "master-plain" in table and "independent-own-plain" in table


def test_a_run_file_of_another_plan_or_no_run_at_all_is_refused(
    tiny_config, tmp_path, capsys
) -> None:
    plan = write_toml(tmp_path / "plan.toml", TINY_PLAN, DEFAULT_PLAN)
    args = _args(plan, tiny_config, tmp_path)
    path = run_file(tmp_path / "study", "master-plain", 0)
    path.parent.mkdir()
    other = {"variant": "master-plain", "seed": 0, "episodes": 500, "eval_seed": 1000}
    path.write_text(json.dumps({**other, "eval_episodes": 2, "learner": {}}))
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "another plan or learner configuration (episodes differ)" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1

    path.write_text("{not json")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "cannot be read" in err and "move it aside" in err, err
    assert path.read_text() == "{not json"  # nothing lost

    path.unlink()
    assert main([*args, "--report-only"]) == 2
    assert "holds no finished run of the plan yet" in capsys.readouterr().err


def test_the_shipped_plan_is_the_one_docs_results_describes() -> None:
    plan = load_plan()
    assert plan.learners == ("master-plain", "independent-own-plain", "independent-shared-plain")
    assert (plan.seeds, plan.episodes, plan.eval_episodes) == (20, 500, 100)
    assert [(c.first, c.second) for c in plan.contrasts] == [
        ("master-plain", "independent-shared-plain"),
        ("master-plain", "independent-own-plain"),
    ]


def test_the_measures_of_a_run() -> None:
    """Episodes to the target counted once a full window has passed, censored at the budget
    + 1 when never reached; the largest fall below the running peak after it."""
    plan = load_plan()
    window = 3
    curve = [0.0, 0.5, 0.9, 0.6, 0.95, 0.7] + [0.7] * (plan.episodes - 6)
    run = {"moving_success": curve, "eval": {"success_rate": 0.5}}
    measures = run_measures(run, plan, window)
    assert measures["reached"] == 3
    assert measures["episodes_to_target"] == 3
    assert measures["largest_fall"] == pytest.approx(0.9 - 0.6)
    assert measures["auc"] == pytest.approx(sum(curve) / len(curve))
    never = run_measures({"moving_success": [0.1] * plan.episodes, "eval": run["eval"]}, plan, 3)
    assert (never["reached"], never["episodes_to_target"]) == (None, plan.episodes + 1)
    assert never["largest_fall"] is None
    assert largest_fall([0.9, 0.5, 1.0, 0.2], 1) == pytest.approx(0.8)


@pytest.mark.parametrize(
    ("mean", "half", "expected_lower", "expected_higher"),
    [
        (-30.0, 10.0, "first", "second"),  # below zero: the first has fewer, a smaller area
        (30.0, 10.0, "second", "first"),
        (0.0, 10.0, "equivalent", "equivalent"),  # inside ±25
        (10.0, 20.0, "undecided", "undecided"),  # crosses zero and the margin
        (math.nan, 1.0, "undecided", "undecided"),
    ],
)
def test_the_decision_rule(mean, half, expected_lower, expected_higher) -> None:
    lower = next(m for m in MEASURES if m.better == "lower")
    higher = next(m for m in MEASURES if m.better == "higher")
    assert decide(mean, half, 25.0, lower) == expected_lower
    assert decide(mean, half, 25.0, higher) == expected_higher
