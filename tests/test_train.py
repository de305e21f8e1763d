"""mav-master train and eval: a smoke run, determinism, resume after a kill."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import re
import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from toml_edit import write_toml

from mav_master.cli import main
from mav_master.estimation.estimator import PairObservation
from mav_master.lab.evaluate import evaluation_seeds, run_episodes, summarise
from mav_master.lab.learner_config import load_learner
from mav_master.lab.train import CHECKPOINT, train
from mav_master.policy.actions import MIRRORED, Action
from mav_master.policy.policy_file import LearnedPolicy

# The short run: goals within 15 m at any bearing, 40 actions at most (random actions reach
# none of them), 60 episodes, exploration decaying over the first 30.
SHORT_GOAL_MAX_M, SHORT_STEPS, SHORT_EPISODES, SHORT_DECAY = 15.0, 40, 60, 30
STALLED_S = 120.0  # wall seconds without progress that stop a stalled training run


def _train(config: Path, out: Path, episodes: int, *extra: str) -> None:
    args = ["train", "--config", str(config), "--episodes", str(episodes), "--seed", "7"]
    if "--workers" not in extra:
        args += ["--workers", "1"]
    assert main([*args, "--out", str(out), *extra]) == 0


def _log(out: Path) -> list[dict[str, str]]:
    with open(out / "log.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _complete_rows(log: Path) -> int:
    """Rows of a log that another process may be appending to: whole lines only."""
    try:
        return max(log.read_text().count("\n") - 1, 0)
    except FileNotFoundError:
        return 0


def _weights(out: Path) -> list[torch.Tensor]:
    state = torch.load(out / "policy.pt", weights_only=False)
    return [t for agent in state["agents"] for t in agent["online"].values()]


def _buffers(out: Path) -> list[dict[str, np.ndarray]]:
    return [a["buffer"] for a in torch.load(out / CHECKPOINT, weights_only=False)["agents"]]


def test_a_tiny_training_run_writes_everything(tiny_config, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    _train(tiny_config, out, 3)
    assert "trained 3 episodes" in capsys.readouterr().out
    rows = _log(out)
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert all(0 < int(r["steps"]) <= 12 for r in rows)
    assert float(rows[-1]["loss"]) > 0  # updates happened after the episodes
    assert (out / "rewards.png").read_bytes()[:4] == b"\x89PNG"
    assert any((out / "tensorboard").iterdir())
    report_args = ["eval", "--policy", str(out / "policy.pt"), "--episodes", "2"]
    assert main([*report_args, "--config", str(tiny_config), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["episodes"] == 2 and 0.0 <= report["success_rate"] <= 1.0
    assert {"mean_time_to_goal_s", "path_efficiency", "peak_swing_m", "drops"} <= set(report)


def test_a_policy_file_records_its_frame_and_is_refused_in_another(
    tiny_config, tmp_path, capsys
) -> None:
    out = tmp_path / "run"
    _train(tiny_config, out, 1)
    assert torch.load(out / "policy.pt", weights_only=True)["frame"] == "goal-heading"
    paper = ["eval", "--policy", str(out / "policy.pt"), "--scenario", "paper", "--episodes", "1"]
    assert main([*paper, "--config", str(tiny_config)]) == 2
    err = capsys.readouterr().err
    assert "learned its state in the 'goal-heading' frame" in err and "'home'" in err
    assert "Traceback" not in err


def test_the_same_seed_gives_the_same_run(tiny_config, tmp_path) -> None:
    _train(tiny_config, tmp_path / "a", 3)
    _train(tiny_config, tmp_path / "b", 3)
    assert _log(tmp_path / "a") == _log(tmp_path / "b")
    for x, y in zip(_weights(tmp_path / "a"), _weights(tmp_path / "b"), strict=True):
        assert torch.equal(x, y)


def test_each_transition_is_stored_with_its_mirror_image(tiny_config, tmp_path) -> None:
    """With ``mirror_transitions`` the replay buffer holds every flown transition followed by
    its mirror image: the same reward, the mirrored states, the turn the other way."""
    _train(tiny_config, tmp_path / "run", 2)
    buffer = _buffers(tmp_path / "run")[0]
    obs, nxt, actions = buffer["obs"], buffer["next_obs"], buffer["actions"]
    assert len(obs) % 2 == 0 and len(obs) > 0
    for i in range(0, len(obs), 2):
        assert np.array_equal(PairObservation.mirror(obs[i]), obs[i + 1])
        assert np.array_equal(PairObservation.mirror(nxt[i]), nxt[i + 1])
        assert actions[i + 1] == MIRRORED[Action(actions[i])]
    assert np.array_equal(buffer["rewards"][::2], buffer["rewards"][1::2])
    assert {Action.RIGHT, Action.LEFT} <= set(actions.tolist())

    write_toml(tiny_config, {"ddqn": {"mirror_transitions": False}}, tiny_config)
    _train(tiny_config, tmp_path / "plain", 2)
    plain = _buffers(tmp_path / "plain")[0]
    assert 2 * len(plain["obs"]) == len(obs)


def test_independent_agents_seeing_the_whole_state_store_each_others_mirror(
    tiny_config, tmp_path
) -> None:
    """In the mirror image the drones swap sides: each shared-state agent's mirrored
    transition is the other's, seen in the mirror, with the other's wheel."""
    _train(tiny_config, tmp_path / "run", 2, "--learner", "independent-shared")
    left, right = _buffers(tmp_path / "run")
    assert left["obs"].shape[1] == right["obs"].shape[1] == 14
    assert np.array_equal(left["obs"], right["obs"])
    for i in range(0, len(left["obs"]), 2):
        assert np.array_equal(PairObservation.mirror(left["obs"][i]), left["obs"][i + 1])
        assert left["actions"][i + 1] == right["actions"][i]
        assert right["actions"][i + 1] == left["actions"][i]
    assert not np.array_equal(left["actions"][::2], right["actions"][::2])  # wheels of their own


def test_two_env_workers_give_the_run_one_gives(tiny_config, tmp_path) -> None:
    """A round's episodes act with the network of its start, so workers change only speed."""
    _train(tiny_config, tmp_path / "one", 4, "--workers", "1")
    _train(tiny_config, tmp_path / "two", 4, "--workers", "2")
    assert _log(tmp_path / "one") == _log(tmp_path / "two")
    for x, y in zip(_weights(tmp_path / "one"), _weights(tmp_path / "two"), strict=True):
        assert torch.equal(x, y)


def test_per_step_updates_learn_inside_an_episode_in_one_process(
    tiny_config, tmp_path, capsys
) -> None:
    per_step = tmp_path / "per_step.toml"
    write_toml(per_step, {"ddqn": {"per_step_updates": True}}, tiny_config)
    _train(per_step, tmp_path / "run", 2)
    assert [int(r["episode"]) for r in _log(tmp_path / "run")] == [1, 2]
    args = ["train", "--config", str(per_step), "--episodes", "2", "--workers", "2"]
    assert main([*args, "--out", str(tmp_path / "two")]) == 2
    assert "train with --workers 1" in capsys.readouterr().err


def _wait_for_progress(proc: subprocess.Popen, episodes: int, done: int) -> None:
    """Read ``proc``'s progress bar (its stderr) until it shows ``done`` episodes of
    ``episodes``; each episode's row is written before the bar moves. A wall-time limit only
    stops a stalled run."""
    shown, bar = b"", re.compile(rb"(\d+)/%d\b" % episodes)
    while not any(int(n) >= done for n in bar.findall(shown)):
        assert select.select([proc.stderr], [], [], STALLED_S)[0], "no progress: stalled"
        chunk = os.read(proc.stderr.fileno(), 4096)
        assert chunk, f"the run ended before episode {done}: {shown[-300:]!r}"
        shown += chunk


def test_a_run_killed_and_resumed_ends_where_an_uninterrupted_one_does(
    tiny_config, tmp_path
) -> None:
    episodes = 8  # the kill comes on the run's own progress, at episode 3
    whole = tmp_path / "whole"
    _train(tiny_config, whole, episodes)
    killed = tmp_path / "killed"
    args = [sys.executable, "-m", "mav_master.cli", "train", "--config", str(tiny_config)]
    args += ["--episodes", str(episodes), "--seed", "7", "--out", str(killed)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _wait_for_progress(proc, episodes, 3)  # the checkpoint after episode 2, then one more row
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 3 <= _complete_rows(killed / "log.csv") < episodes, "not killed mid-run"
    _train(tiny_config, killed, episodes, "--resume")
    assert _log(killed) == _log(whole)
    for x, y in zip(_weights(killed), _weights(whole), strict=True):
        assert torch.equal(x, y)


def test_a_second_run_into_the_same_folder_is_refused(tiny_config, tmp_path, capsys) -> None:
    _train(tiny_config, tmp_path / "a", 2)
    args = ["train", "--config", str(tiny_config), "--episodes", "2", "--out", str(tmp_path / "a")]
    assert main(args) == 2
    assert "use --resume" in capsys.readouterr().err


class RandomPolicy:
    """Each action drawn uniformly: the floor a learner has to rise above."""

    name = "random"
    action_mode = "master"

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray, situation: object) -> Action:
        return Action(int(self.rng.integers(3)))


@pytest.mark.slow(minutes=4)
def test_a_short_training_run_beats_a_random_policy(tmp_path) -> None:
    """Near goals at any bearing: 60 episodes already deliver where random actions do not,
    on evaluation seeds it never trained on (training seed 5; evaluation seeds from 31)."""
    config = load_learner()
    near = dataclasses.replace(
        config.scenario, start="airborne", goal_distance_max_m=SHORT_GOAL_MAX_M,
        max_steps=SHORT_STEPS,
    )  # fmt: skip
    config = dataclasses.replace(
        config,
        scenario=near,
        ddqn=dataclasses.replace(config.ddqn, epsilon_decay_episodes=SHORT_DECAY),
    )
    train(config, tmp_path / "run", SHORT_EPISODES, seed=5, progress=False)
    learned = LearnedPolicy(tmp_path / "run" / "policy.pt", config.scenario.frame)
    seeds = evaluation_seeds(31, 16)
    trained = summarise(run_episodes(learned, seeds, config))
    # Random actions mostly fly to the step limit: half the seeds bound their rate well enough.
    floor = summarise(run_episodes(RandomPolicy(0), seeds[:8], config))
    assert trained["success_rate"] >= floor["success_rate"] + 0.4, (trained, floor)
