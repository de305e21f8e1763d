"""mav-master compare: named variants, resumable runs, the process pool and Ray."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from toml_edit import write_toml

from mav_master.cli import main
from mav_master.lab.compare_runs import LEARNER, RESULT
from mav_master.lab.compare_stats import ci95, contrast_of, episodes_to
from mav_master.lab.learner_config import DEFAULT_LEARNER, load_learner
from mav_master.lab.train import CHECKPOINT
from mav_master.lab.variants import CONTRASTS, VARIANTS, guided_episodes

RAY = str(Path(sys.executable).with_name("ray"))


def _compare(config: Path, out: Path, work: Path, variants: str, *extra: str) -> dict:
    args = ["compare", "--config", str(config), "--variants", variants, "--seeds", "2"]
    args += ["--eval-episodes", "2", "--out", str(out), "--work", str(work), *extra]
    assert main(args) == 0
    return json.loads((out / "summary.json").read_text())


def _shape(value: object) -> object:
    """The structure of a summary: its keys and list lengths, not its figures."""
    if isinstance(value, dict):
        return {k: _shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_shape(v) for v in value]
    return type(value).__name__ if value is not None else "none"


def _figures(summary: dict) -> list[tuple]:
    """What a run learnt and how it flew, without the wall times."""
    return [
        (r["variant"], r["seed"], r["moving_success"], r["returns"], r["eval"]["outcomes"])
        for r in summary["runs"]
    ]


def test_compare_summarises_each_variant_and_a_rerun_skips_finished_runs(
    tiny_config, tmp_path, capsys
) -> None:
    out, work = tmp_path / "results", tmp_path / "work"
    summary = _compare(tiny_config, out, work, "master,independent-shared")
    assert [(r["variant"], r["seed"]) for r in summary["runs"]] == [
        ("master", 0),
        ("independent-shared", 0),
        ("master", 1),
        ("independent-shared", 1),
    ]
    assert all(
        r["eval_seed"] == 1000 + r["seed"] and r["eval"]["episodes"] == 2 for r in summary["runs"]
    )
    for name in ("master", "independent-shared"):
        s = summary["variants"][name]
        assert len(s["episodes_to_80"]) == len(s["eval_success_per_seed"]) == 2
        mean, _ = s["eval_success_mean_ci95"]
        assert mean == sum(s["eval_success_per_seed"]) / 2
    assert (out / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"
    assert "reached 80 %" in capsys.readouterr().out
    table = (out / "table.md").read_text().splitlines()
    assert [row.split(" | ")[0] for row in table[2:4]] == ["| master", "| independent-shared"]
    reached = summary["variants"]["master"]["reached"]
    assert table[2].split(" | ")[1] == f"{reached}/2"
    [contrast] = summary["contrasts"]  # the one of these two variants
    assert (contrast["first"], contrast["second"], contrast["seeds"]) == (
        "master",
        "independent-shared",
        [0, 1],
    )
    assert table[-1].startswith("| master − independent-shared: the architecture alone")

    # A killed compare: one run finished training but not its evaluation, one not at all.
    (work / "master-seed1" / RESULT).unlink()
    shutil.rmtree(work / "independent-shared-seed1")
    kept = (work / "master-seed0" / RESULT).read_text()
    again = _compare(tiny_config, out, work, "master,independent-shared")
    assert (work / "master-seed0" / RESULT).read_text() == kept  # skipped, not re-run
    resumed = {(r["variant"], r["seed"]): r["resumed"] for r in again["runs"]}
    assert resumed[("master", 1)] and not resumed[("independent-shared", 1)]
    assert _figures(again) == _figures(summary)


def test_other_evaluation_settings_re_evaluate_and_other_training_is_refused(
    tiny_config, tmp_path, capsys
) -> None:
    out, work = tmp_path / "results", tmp_path / "work"
    first = _compare(tiny_config, out, work, "master")
    again = _compare(tiny_config, out, work, "master", "--eval-episodes", "3")
    assert [r["moving_success"] for r in again["runs"]] == [
        r["moving_success"] for r in first["runs"]
    ]
    assert [r["train_wall_s"] for r in again["runs"]] == [r["train_wall_s"] for r in first["runs"]]
    assert all(r["eval_episodes"] == r["eval"]["episodes"] == 3 for r in again["runs"])
    on_disk = json.loads((work / "master-seed0" / RESULT).read_text())
    assert on_disk["eval"]["episodes"] == 3 and "episodes_to_80" not in on_disk
    args = ["compare", "--config", str(tiny_config), "--variants", "master", "--seeds", "1"]
    args += ["--episodes", "4", "--out", str(out), "--work", str(work)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "another learner configuration (train.episodes differ)" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("bad", ["master,nope", "master,master", ","])
def test_unknown_or_repeated_variants_are_refused(bad, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["compare", "--variants", bad])
    assert exit_.value.code == 2
    assert "expected distinct names from master" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_head(tmp_path) -> tuple[str, dict[str, str]]:
    """A one-machine Ray cluster of two CPUs, as `ray start --head` makes one, with its own
    authentication token; the address, and the environment a driver presents it from.

    `--block` keeps the head in one process that stops all of its own when it is ended, so
    that the test never touches another Ray on the machine (as `ray stop` would)."""
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    port = _free_port()
    start = [RAY, "start", "--head", "--block", "--num-cpus", "2", "--port", str(port)]
    start += ["--include-dashboard", "false", "--disable-usage-stats"]
    log = tmp_path / "ray-head.log"
    with open(log, "w") as out:
        head = subprocess.Popen(start, stdout=out, stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 180.0  # wall: Ray's start-up has no simulated clock
        while "Ray runtime started" not in log.read_text():
            assert head.poll() is None, f"ray start failed: {log.read_text()}"
            assert time.monotonic() < deadline, "ray start took over 180 s"
            time.sleep(0.2)
        yield f"127.0.0.1:{port}", env
    finally:
        head.terminate()
        try:
            head.wait(180)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time on the machine
def test_compare_runs_on_a_ray_cluster(tiny_config, tmp_path, ray_head) -> None:
    """`mav-master compare --ray ADDRESS` as a user runs it against a cluster: each run a Ray
    task there, the SB3 baseline and oracle-free independent agents among them."""
    address, env = ray_head
    out, work = tmp_path / "results", tmp_path / "work"
    args = [str(Path(sys.executable).with_name("mav-master")), "compare", "--ray", address]
    variants = "independent-shared-plain,sb3-dqn"  # one run each: two Ray tasks
    args += ["--config", str(tiny_config), "--variants", variants, "--seeds", "1"]
    args += ["--eval-episodes", "2", "--out", str(out), "--work", str(work)]
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"on Ray ({address})" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    runs = {(r["variant"], r["seed"]): r for r in summary["runs"]}
    assert set(runs) == {(v, 0) for v in variants.split(",")}
    assert all(len(r["moving_success"]) == 3 for r in runs.values())
    assert all((work / f"{v}-seed{s}" / RESULT).exists() for v, s in runs)


@pytest.mark.slow(minutes=1)
@pytest.mark.xdist_group("ray")
def test_ray_local_gives_the_summary_the_process_pool_gives(tiny_config, tmp_path) -> None:
    variants = "master"  # two seeds: two tasks, each on its own seeds
    pool = _compare(tiny_config, tmp_path / "a", tmp_path / "wa", variants)
    ray = _compare(tiny_config, tmp_path / "b", tmp_path / "wb", variants, "--ray", "local")
    assert _shape(ray) == _shape(pool)
    assert _figures(ray) == _figures(pool)  # the same seeds learn the same on either


def test_the_compare_statistics() -> None:
    # Student's t, two-sided 95 %, for 2, 22 and 68 degrees of freedom (printed tables).
    mean, half = ci95([0.8, 0.9, 1.0])
    assert mean == pytest.approx(0.9) and half == pytest.approx(4.3027 * 0.1 / 3**0.5, rel=1e-4)
    assert ci95([0.5])[1] != ci95([0.5])[1]  # no interval from one seed: NaN, not 0
    many = [float(i % 2) for i in range(23)]
    assert ci95(many)[1] == pytest.approx(2.0739 * statistics.stdev(many) / 23**0.5, rel=1e-4)
    wide = many * 3
    assert ci95(wide)[1] == pytest.approx(1.9955 * statistics.stdev(wide) / 69**0.5, rel=1e-4)
    guided_then_learned = [1.0] * 50 + [0.5] * 50 + [0.8] * 20
    assert episodes_to(0.8, guided_then_learned, window=10, unguided_from=50) == 101
    assert episodes_to(0.8, guided_then_learned, window=10, unguided_from=0) == 10
    assert episodes_to(0.9, guided_then_learned, window=10, unguided_from=50) is None
    assert set(VARIANTS) >= {"master", "master-plain", "independent-own", "sb3-dqn"}


def test_guided_runs_count_episodes_to_80_only_once_the_oracle_has_let_go() -> None:
    config = load_learner(DEFAULT_LEARNER)
    decay = config.ddqn.epsilon_decay_episodes
    guided = {name: guided_episodes(v, config) for name, v in VARIANTS.items()}
    assert guided["master"] == guided["independent-shared"] == decay > 0
    assert guided["master-plain"] == guided["independent-own-plain"] == guided["sb3-dqn"] == 0


def test_a_contrast_pairs_the_runs_of_one_seed_and_counts_both_from_one_episode() -> None:
    def run(variant: str, seed: int, success: float, reached_at: int | None) -> dict:
        curve = [0.0] * 20 if reached_at is None else [0.0] * (reached_at - 1) + [0.9] * 20
        return {"variant": variant, "seed": seed, "eval": {"success_rate": success},
                "moving_success": curve}  # fmt: skip

    runs = [run("master", 0, 1.0, 12), run("master", 1, 0.9, 15), run("master", 2, 0.8, 16)]
    runs += [run("master-plain", 1, 0.7, 4), run("master-plain", 0, 0.6, None)]
    oracle = next(c for c in CONTRASTS if (c.first, c.second) == ("master", "master-plain"))
    c = contrast_of(oracle, runs, window=2, guided=10)
    assert c["seeds"] == [0, 1]  # seed 2 has no partner
    assert c["success_difference_per_seed"] == pytest.approx([0.4, 0.2])
    assert c["success_difference_mean_ci95"][0] == pytest.approx(0.3)
    # master-plain reached 80 % at episode 4, but counted from the guided master's episode 12
    # (10 guided and a window of 2) it is 12: as soon as the master could have.
    assert c["episodes_to_80_difference_per_seed"] == [None, 15 - 12]
    assert c["episodes_to_80_counted_from"] == 12


def test_a_compare_stops_on_a_checkpoint_of_another_budget(tiny_config, tmp_path, capsys):
    out, work = tmp_path / "results", tmp_path / "work"
    _compare(tiny_config, out, work, "master")
    (work / "master-seed0" / RESULT).unlink()  # trained for 3, killed before its result
    args = ["compare", "--config", str(tiny_config), "--variants", "master", "--seeds", "1"]
    args += ["--episodes", "2", "--out", str(out), "--work", str(work)]
    assert main(args) == 2
    assert "another learner configuration (train.episodes differ)" in capsys.readouterr().err


def test_a_compare_refuses_runs_of_another_learner_configuration(tiny_config, tmp_path, capsys):
    out, work = tmp_path / "results", tmp_path / "work"
    _compare(tiny_config, out, work, "master")
    recorded = json.loads((work / "master-seed0" / LEARNER).read_text())
    assert recorded["ddqn"]["gamma"] == 0.9 and recorded["train"]["episodes"] == 3
    other = write_toml(tmp_path / "other.toml", {"ddqn": {"gamma": 0.8}}, tiny_config)
    args = ["compare", "--config", str(other), "--variants", "master", "--seeds", "1"]
    args += ["--eval-episodes", "2", "--out", str(out), "--work", str(work)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "another learner configuration (ddqn.gamma differ)" in err and "Traceback" not in err
    # A killed run under the other configuration would have resumed the wrong run: also refused.
    (work / "master-seed0" / RESULT).unlink()
    assert main(args) == 2
    assert "ddqn.gamma differ" in capsys.readouterr().err
    # A folder that does not say what it was trained with is not guessed at.
    (work / "master-seed0" / LEARNER).unlink()
    assert main(args) == 2
    assert "does not record the learner configuration" in capsys.readouterr().err
    assert (work / "master-seed0" / CHECKPOINT).exists()  # nothing was lost
    (work / "master-seed0" / LEARNER).write_text('{"ddqn": ')  # cut short by hand
    assert main(args) == 2
    assert "learner.json cannot be read back" in capsys.readouterr().err


def test_the_sb3_baseline_resumes_and_acts_and_writes_only_its_folder(tiny_config, tmp_path):
    from mav_master.lab.env import MasterSlaveCarryEnv
    from mav_master.lab.sb3_baseline import Sb3Policy, train_sb3

    config = load_learner(tiny_config)
    before = set(Path(tempfile.gettempdir()).glob("SB3-*"))
    run = tmp_path / "sb3"
    assert len(train_sb3(config, run, 2, seed=0).history) == 2
    resumed = train_sb3(config, run, 3, seed=0, resume=True)
    assert [h["episode"] for h in resumed.history] == [1, 2, 3]
    assert set(Path(tempfile.gettempdir()).glob("SB3-*")) <= before  # SB3 made no folder
    env = MasterSlaveCarryEnv(config)
    obs, _ = env.reset(seed=1)
    policy = Sb3Policy(run, config)
    assert policy.act(obs, env.situation()) in (0, 1, 2)
