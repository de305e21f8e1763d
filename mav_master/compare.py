"""``mav-master compare``: the paper's claims, measured.

Both learners (the master alone, and two independent agents) are trained with the same
configuration and budget on each of several seeds; then each final policy is evaluated. The
output is learning curves (mean and 95 % confidence interval over the seeds), the episodes
each learner took to reach 80 % moving success, and the processing per step on the master,
on the slave, and on each drone of the independent pair.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.plot import plt
from mav_master.actions import setpoints, wheel_speeds
from mav_master.config import load_master
from mav_master.ddqn import greedy_action
from mav_master.evaluate import evaluate
from mav_master.learner_config import LearnerConfig
from mav_master.policy_file import LearnedPolicy
from mav_master.train import train
from mav_slave.config import load_slave
from mav_slave.relay import check

LEARNER_NAMES = ("master", "independent")
SUCCESS_TARGET = 0.8

# Two-sided 95 % Student-t quantiles by degrees of freedom.
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


@dataclass(frozen=True)
class Job:
    learner: str
    seed: int
    out_dir: Path
    episodes: int
    eval_episodes: int


def _run(job_and_config: tuple[Job, LearnerConfig]) -> dict[str, object]:
    job, config = job_and_config
    started = time.perf_counter()
    result = train(config, job.out_dir, job.episodes, job.seed, job.learner, progress=False)
    wall_s = time.perf_counter() - started
    report = evaluate(
        LearnedPolicy(job.out_dir / "policy.pt", config.scenario.frame),
        job.eval_episodes,
        100 + job.seed,
        config,
    )
    return {
        "learner": job.learner,
        "seed": job.seed,
        "train_wall_s": wall_s,
        "moving_success": [float(h["moving_success"]) for h in result.history],
        "returns": [float(h["return"]) for h in result.history],
        "eval": report,
    }


def ci95(values: list[float]) -> tuple[float, float]:
    """Mean and half-width of the 95 % confidence interval (Student's t)."""
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, 0.0
    t = _T95.get(len(values) - 1, 1.96)
    return mean, t * statistics.stdev(values) / math.sqrt(len(values))


def episodes_to(
    target: float, moving_success: list[float], window: int, unguided_from: int
) -> int | None:
    """The first episode whose window reached ``target`` with no episode in it before
    ``unguided_from``: while exploration is high, the oracle guides it, and an early window's
    success is the oracle's."""
    for i, value in enumerate(moving_success):
        if i + 1 >= unguided_from + window and value >= target:
            return i + 1
    return None


def compare(
    config: LearnerConfig, seeds: int, out_dir: Path, work_dir: Path, workers: int = 2
) -> dict[str, object]:
    episodes, evals = config.train.episodes, config.train.eval_episodes
    jobs = [
        Job(name, seed, work_dir / f"{name}-seed{seed}", episodes, evals)
        for seed in range(seeds)
        for name in LEARNER_NAMES
    ]
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers) as pool:
        runs = pool.map(_run, [(job, config) for job in jobs], chunksize=1)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = {
        "success_window": config.train.success_window,
        "seeds": seeds,
        "episodes": episodes,
        "runs": runs,
        "learners": {
            name: _learner_summary(
                [r for r in runs if r["learner"] == name],
                config.train.success_window,
                config.ddqn.epsilon_decay_episodes,
            )
            for name in LEARNER_NAMES
        },
        "processing_us": processing_per_step(
            work_dir / "master-seed0" / "policy.pt", work_dir / "independent-seed0" / "policy.pt"
        ),
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_curves(runs, out_dir / "learning_curves.png")
    return summary


def _learner_summary(
    runs: list[dict[str, object]], window: int, unguided_from: int
) -> dict[str, object]:
    reached = [
        episodes_to(SUCCESS_TARGET, r["moving_success"], window, unguided_from) for r in runs
    ]
    hit = [e for e in reached if e is not None]
    success = [r["eval"]["success_rate"] for r in runs]
    return {
        "episodes_to_80": reached,
        "reached": len(hit),
        "median_episodes_to_80": statistics.median(hit) if hit else None,
        "eval_success_mean_ci95": ci95(success),
        "final_moving_success_mean_ci95": ci95([r["moving_success"][-1] for r in runs]),
        "train_wall_s_mean": statistics.fmean(r["train_wall_s"] for r in runs),
    }


def plot_curves(runs: list[dict[str, object]], out_png: Path) -> None:
    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(13, 5))
    for name in LEARNER_NAMES:
        mine = [r for r in runs if r["learner"] == name]
        for key, ax in (("moving_success", ax_s), ("returns", ax_r)):
            curves = np.array([r[key] for r in mine])
            if key == "returns":  # smooth the returns like the success rate
                kernel = np.ones(20) / 20
                curves = np.array([np.convolve(c, kernel, mode="valid") for c in curves])
            x = np.arange(1, curves.shape[1] + 1)
            mean = curves.mean(axis=0)
            half = np.array([ci95(list(col))[1] for col in curves.T])
            (line,) = ax.plot(x, mean, label=f"{name} (n = {len(mine)})")
            ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2)
    ax_s.axhline(SUCCESS_TARGET, color="grey", ls="--", lw=1)
    ax_s.set_ylabel("moving success rate")
    ax_r.set_ylabel("episode return (moving mean of 20)")
    for ax in (ax_s, ax_r):
        ax.set_xlabel("training episode")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle("Master-slave versus independent learners: mean and 95 % CI over seeds")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def processing_per_step(
    master_policy: Path, independent_policy: Path, n: int = 2000
) -> dict[str, float]:
    """CPU time (µs) of one decision on the master, one relayed command on the slave, and one
    decision of each independent drone's own agent."""
    master_cfg = load_master()
    obs = np.zeros(14, dtype=np.float32)
    master = LearnedPolicy(master_policy, master_cfg.state.frame)
    independent = LearnedPolicy(independent_policy, master_cfg.state.frame)

    def cpu_us(fn: Callable[[], None]) -> float:
        start = time.process_time()
        for _ in range(n):
            fn()
        return 1e6 * (time.process_time() - start) / n

    def master_decision() -> None:
        action = master.act(obs, None)
        setpoints(wheel_speeds(action, master_cfg.actions), 0.0, 1, 2)

    net, norm = independent.agents[1]

    def independent_drone() -> None:
        greedy_action(net, norm, obs[7:])

    link = master_cfg.link
    sender = mavlink.MAVLink(None, srcSystem=link.sysid, srcComponent=link.compid)
    sender.signing.secret_key = bytes(32)
    sender.signing.sign_outgoing = True
    frame = setpoints(wheel_speeds(0, master_cfg.actions), 0.0, 1, 2)[1].pack(sender)
    decoder = mavlink.MAVLink(None)
    msg = decoder.parse_buffer(frame)[0]
    slave_cfg = load_slave()

    def slave_command() -> None:
        check(msg, slave_cfg)
        msg.pack(decoder)

    return {
        "master_decision": cpu_us(master_decision),
        "slave_command": cpu_us(slave_command),
        "independent_drone_decision": cpu_us(independent_drone),
    }
