"""``mav-master compare``: the paper's claims, measured on named variants.

Each variant (``VARIANTS``) is trained with the same scenario, budget and seeds, then its
final policy is evaluated greedily on held-out seeds. The output is the learning curves of all
variants (mean and 95 % confidence interval over the seeds), the episodes each took to reach
80 % moving success, the variants set against each other seed by seed (``CONTRASTS``), and
the in-process processing per step of the master and of the slave.

Runs go through a local process pool, or through Ray (``ray_address``: ``"local"`` starts a
Ray instance on this machine, anything else joins a running cluster), one CPU each. Each run
keeps its own folder under the work folder: a finished run leaves ``result.json`` and is read
back when the compare is run again (and evaluated again from its policy if the evaluation
settings changed); an unfinished one resumes from its checkpoint. The folder records the
learner configuration its run began with, and a run is never continued or read back under
another one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mav_common.atomic import replace_text
from mav_common.errors import UserError
from mav_master.lab.learner_config import LearnerConfig
from mav_master.policies import Policy

SUCCESS_TARGET = 0.8
# Run seed s is evaluated on evaluation seed 1000 + s: seeds that no training, tuning or
# other evaluation in docs/results.md has used.
EVAL_SEED_BASE = 1000
RESULT = "result.json"
LEARNER = "learner.json"  # the configuration a run was trained with, as compare gave it


def _same(config: LearnerConfig) -> LearnerConfig:
    return config


def _no_oracle(config: LearnerConfig) -> LearnerConfig:
    ddqn = dataclasses.replace(config.ddqn, demo_episodes=0, guided_exploration=0.0)
    return dataclasses.replace(config, ddqn=ddqn)


def _home_frame(config: LearnerConfig) -> LearnerConfig:
    return dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, frame="home"))


@dataclass(frozen=True)
class Variant:
    name: str
    learner: str  # a key of mav_master.lab.learners.LEARNERS, or the SB3 baseline's
    what: str
    configure: Callable[[LearnerConfig], LearnerConfig] = _same


VARIANTS = {
    v.name: v
    for v in (
        Variant("master", "master", "the paper's master-slave DDQN, the defaults"),
        Variant(
            "master-plain",
            "master",
            "the same with no oracle: no demonstrations, plain epsilon-greedy",
            _no_oracle,
        ),
        Variant("independent-own", "independent", "two DDQN agents, each its own 7-D state"),
        Variant(
            "independent-shared",
            "independent-shared",
            "two DDQN agents, each the whole 14-D state, each its own wheel",
        ),
        Variant(
            "independent-own-plain",
            "independent",
            "independent-own with no oracle: the paper's foil as the paper would train it",
            _no_oracle,
        ),
        Variant(
            "independent-shared-plain",
            "independent-shared",
            "independent-shared with no oracle: the architecture alone, without the oracle",
            _no_oracle,
        ),
        Variant(
            "master-home-frame",
            "master",
            "the master, state in the paper's home frame",
            _home_frame,
        ),
        Variant("sb3-dqn", "sb3-dqn", "Stable-Baselines3's DQN on the master's observation"),
    )
}


@dataclass(frozen=True)
class Contrast:
    """Two variants set against each other seed by seed: both trained on the same training
    seed and evaluated on the same held-out episodes, so each seed gives one difference."""

    first: str
    second: str
    what: str


CONTRASTS = (
    Contrast("master", "independent-own", "the paper's comparison: each agent its own drone"),
    Contrast("master", "independent-shared", "the architecture alone: the same 14-D state"),
    Contrast("independent-shared", "independent-own", "the information alone: 14-D against 7-D"),
    Contrast("master", "master-plain", "what the oracle's help adds"),
    Contrast("master-plain", "independent-shared-plain", "the architecture alone, with no oracle"),
    Contrast("master-plain", "independent-own-plain", "the paper's comparison, with no oracle"),
    Contrast("master", "master-home-frame", "the goal-heading frame against the home frame"),
    Contrast("master", "sb3-dqn", "this DDQN with its oracle against Stable-Baselines3's DQN"),
    Contrast("master-plain", "sb3-dqn", "this DDQN against Stable-Baselines3's DQN, no oracle"),
)


@dataclass(frozen=True)
class Job:
    variant: str
    seed: int
    out_dir: Path
    episodes: int
    eval_episodes: int

    @property
    def eval_seed(self) -> int:
        return EVAL_SEED_BASE + self.seed


def _run(job_and_config: tuple[Job, LearnerConfig]) -> dict[str, object]:
    """Train and evaluate one run. A run that finished before is read back, and evaluated
    again only if it was evaluated on other episodes."""
    job, base = job_and_config
    variant = VARIANTS[job.variant]
    config = variant.configure(base)
    _check_learner(job, config)
    done = job.out_dir / RESULT
    if done.exists():
        run = _read_json(done)
        if (run.get("eval_seed"), run.get("eval_episodes")) == (job.eval_seed, job.eval_episodes):
            return run
    else:
        run = _train(job, variant, config)
    from mav_master.lab.evaluate import evaluate  # the heavy imports, in the worker

    policy = _policy(job, variant, config)
    report = evaluate(policy, job.eval_episodes, job.eval_seed, config, oracle=False)
    run.update(
        eval_seed=job.eval_seed,
        eval_episodes=job.eval_episodes,
        eval={k: v for k, v in report.items() if k != "episode_results"},
    )
    replace_text(done, json.dumps(run))
    return run


def _train(job: Job, variant: Variant, config: LearnerConfig) -> dict[str, object]:
    """Train the run, or resume it from its checkpoint; its learning curves."""
    started = time.perf_counter()
    if variant.learner == "sb3-dqn":
        from mav_master.lab.sb3_baseline import HISTORY, train_sb3

        resume = (job.out_dir / HISTORY).exists()
        result = train_sb3(config, job.out_dir, job.episodes, job.seed, resume)
    else:
        from mav_master.lab.train import CHECKPOINT, train

        resume = (job.out_dir / CHECKPOINT).exists()
        result = train(
            config, job.out_dir, job.episodes, job.seed, variant.learner, resume, progress=False
        )
    return {
        "variant": job.variant,
        "seed": job.seed,
        "episodes": job.episodes,
        "resumed": resume,
        "train_wall_s": time.perf_counter() - started,
        "moving_success": [float(h["moving_success"]) for h in result.history],
        "returns": [float(h["return"]) for h in result.history],
    }


def _policy(job: Job, variant: Variant, config: LearnerConfig) -> Policy:
    """The run's trained policy, from its folder."""
    if variant.learner == "sb3-dqn":
        from mav_master.lab.sb3_baseline import Sb3Policy

        return Sb3Policy(job.out_dir, config)
    from mav_master.lab.train import POLICY
    from mav_master.policy_file import LearnedPolicy

    return LearnedPolicy(job.out_dir / POLICY, config.scenario.frame)


def _read_json(path: Path) -> dict:
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path} cannot be read back ({exc}): use another --work folder") from None
    if not isinstance(value, dict):
        raise UserError(f"{path} does not hold a JSON object: use another --work folder")
    return value


def _settings(config: dict) -> dict[str, object]:
    """A configuration's settings by ``section.key`` (a section that is not a table, by its
    own name)."""
    return {
        f"{section}.{key}" if isinstance(fields, dict) else section: value
        for section, fields in config.items()
        for key, value in (fields.items() if isinstance(fields, dict) else [(section, fields)])
    }


def _check_learner(job: Job, config: LearnerConfig) -> None:
    """Record the learner configuration a run starts with in its folder (``LEARNER``), or,
    for a run begun before, refuse to go on under another one."""
    mine = json.loads(json.dumps(dataclasses.asdict(config)))
    path = job.out_dir / LEARNER
    if not path.exists():
        if job.out_dir.exists() and any(job.out_dir.iterdir()):
            raise UserError(
                f"{job.out_dir} holds a run that does not record the learner configuration it "
                "was trained with: use another --work folder"
            )
        job.out_dir.mkdir(parents=True, exist_ok=True)
        replace_text(path, json.dumps(mine, indent=1, sort_keys=True))
        return
    theirs = _read_json(path)
    if theirs != mine:
        a, b = _settings(mine), _settings(theirs)
        differ = sorted(name for name in a.keys() | b.keys() if a.get(name) != b.get(name))
        raise UserError(
            f"{job.out_dir} was trained with another learner configuration "
            f"({', '.join(differ) or 'its layout'} differ): use another --work folder"
        )


def run_jobs(
    jobs: list[Job], config: LearnerConfig, workers: int, ray_address: str | None
) -> list[dict[str, object]]:
    """Each job on a local process pool of ``workers``, or as a Ray task of one CPU."""
    tasks = [(job, config) for job in jobs]
    if ray_address is None:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            return pool.map(_run, tasks, chunksize=1)
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    local = ray_address == "local"
    try:
        ray.init(
            address=ray_address,  # "local": always a new instance, never one found running
            num_cpus=workers if local else None,
            include_dashboard=False,
            log_to_driver=False,
        )
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise UserError(f"cannot reach a Ray cluster at {ray_address}: {exc}") from None
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_run)
        return ray.get([remote.remote(task) for task in tasks])
    finally:
        ray.shutdown()


def ci95(values: list[float]) -> tuple[float, float]:
    """Mean and half-width of the 95 % confidence interval (Student's t over the values)."""
    if not values:
        return math.nan, math.nan
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, math.nan
    from scipy.stats import t as student_t  # scipy.stats takes a second to import

    t = float(student_t.ppf(0.975, len(values) - 1))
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


def guided_episodes(variant: Variant, config: LearnerConfig) -> int:
    """The training episodes of exploration's decay, for a variant whose exploration the
    oracle guides (none otherwise): while exploration is high, the moving success is more the
    oracle's than the learner's, so episodes to 80 % is counted only after them. (At the
    exploration's end the oracle still picks ``epsilon_end`` × ``guided_exploration`` of the
    steps.)"""
    ddqn = variant.configure(config).ddqn
    if variant.learner == "sb3-dqn" or ddqn.guided_exploration <= 0:
        return 0
    return ddqn.epsilon_decay_episodes


def compare(
    config: LearnerConfig,
    variants: list[str],
    seeds: list[int],
    out_dir: Path,
    work_dir: Path,
    eval_episodes: int,
    workers: int = 2,
    ray_address: str | None = None,
) -> dict[str, object]:
    episodes = config.train.episodes
    jobs = [
        Job(name, seed, work_dir / f"{name}-seed{seed}", episodes, eval_episodes)
        for seed in seeds
        for name in variants
    ]
    started = time.perf_counter()
    runs = run_jobs(jobs, config, workers, ray_address)
    window = config.train.success_window
    guided = {name: guided_episodes(VARIANTS[name], config) for name in variants}
    for run in runs:
        run["episodes_to_80"] = episodes_to(
            SUCCESS_TARGET, run["moving_success"], window, guided[run["variant"]]
        )
    summary = {
        "scenario": dataclasses.asdict(config.scenario),
        "success_window": window,
        "success_target": SUCCESS_TARGET,
        "seeds": seeds,
        "episodes": episodes,
        "eval_episodes": eval_episodes,
        "wall_s": time.perf_counter() - started,
        "runs": runs,
        "variants": {
            name: {
                "what": VARIANTS[name].what,
                "guided_episodes": guided[name],
                "episodes_to_80_counted_from": guided[name] + window,
                **_variant_summary([r for r in runs if r["variant"] == name]),
            }
            for name in variants
        },
        "contrasts": [
            _contrast(c, runs, window, max(guided[c.first], guided[c.second]))
            for c in CONTRASTS
            if c.first in variants and c.second in variants
        ],
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (out_dir / "table.md").write_text(results_table(summary))
    plot_curves(runs, variants, out_dir / "learning_curves.png")
    return summary


def results_table(summary: dict[str, object]) -> str:
    """The variants' figures as a Markdown table, every number read from ``summary``: what
    docs/results.md shows, so that a reader can check it against summary.json."""

    def pm(mean_half: list[float], scale: float = 1.0, digits: int = 0) -> str:
        mean, half = mean_half
        if mean != mean:  # NaN: nothing to average
            return "–"
        shown = f"{mean * scale:.{digits}f}"
        return shown if half != half else f"{shown} ± {half * scale:.{digits}f}"

    seeds = len(summary["seeds"])
    lines = [
        "| variant | seeds reaching 80 % | episodes to 80 % (mean ± 95 % CI) "
        "| held-out greedy success, % (mean ± 95 % CI) | path efficiency | training min per run |",
        "|---|---|---|---|---|---|",
    ]
    for name, v in summary["variants"].items():
        lines.append(
            f"| {name} | {v['reached']}/{seeds} | {pm(v['episodes_to_80_mean_ci95'])} "
            f"(from {v['episodes_to_80_counted_from']}) "
            f"| {pm(v['eval_success_mean_ci95'], 100.0, 1)} "
            f"| {pm(v['path_efficiency_mean_ci95'], 1.0, 3)} "
            f"| {v['train_wall_s_mean'] / 60.0:.1f} |"
        )
    if summary.get("contrasts"):
        lines += [
            "",
            "| contrast (first less second, seed by seed) | seeds | held-out success, "
            "points (mean ± 95 % CI) | episodes to 80 % (counted from; seeds where both "
            "reached it) |",
            "|---|---|---|---|",
        ]
    for c in summary.get("contrasts", []):
        both = sum(d is not None for d in c["episodes_to_80_difference_per_seed"])
        lines.append(
            f"| {c['first']} − {c['second']}: {c['what']} | {len(c['seeds'])} "
            f"| {pm(c['success_difference_mean_ci95'], 100.0, 1)} "
            f"| {pm(c['episodes_to_80_difference_mean_ci95'])} "
            f"(from {c['episodes_to_80_counted_from']}; {both} seeds) |"
        )
    return "\n".join(lines) + "\n"


def _variant_summary(runs: list[dict[str, object]]) -> dict[str, object]:
    reached = [r["episodes_to_80"] for r in runs]
    hit = [e for e in reached if e is not None]
    evals = [r["eval"] for r in runs]
    won = [e["path_efficiency"] for e in evals if e["successes"]]
    return {
        "episodes_to_80": reached,
        "reached": len(hit),
        "episodes_to_80_mean_ci95": ci95(hit),
        "eval_success_mean_ci95": ci95([e["success_rate"] for e in evals]),
        "eval_success_per_seed": [e["success_rate"] for e in evals],
        "path_efficiency_mean_ci95": ci95(won),
        "final_moving_success_mean_ci95": ci95([r["moving_success"][-1] for r in runs]),
        "train_wall_s_mean": statistics.fmean(r["train_wall_s"] for r in runs),
    }


def _contrast(
    contrast: Contrast, runs: list[dict[str, object]], window: int, guided: int
) -> dict[str, object]:
    """Per seed, the first variant's held-out success less the second's, and its episodes to
    80 % less the second's: both counted after the ``guided`` episodes of the more guided of
    the two, on the seeds where both reached it. Mean and 95 % CI of each."""
    by_seed = {
        name: {r["seed"]: r for r in runs if r["variant"] == name}
        for name in (contrast.first, contrast.second)
    }
    first, second = by_seed[contrast.first], by_seed[contrast.second]
    seeds = sorted(set(first) & set(second))
    success = [first[s]["eval"]["success_rate"] - second[s]["eval"]["success_rate"] for s in seeds]
    reached = [
        tuple(
            episodes_to(SUCCESS_TARGET, run[s]["moving_success"], window, guided)
            for run in (first, second)
        )
        for s in seeds
    ]
    faster = [a - b for a, b in reached if a is not None and b is not None]
    return {
        "first": contrast.first,
        "second": contrast.second,
        "what": contrast.what,
        "seeds": seeds,
        "episodes_to_80_counted_from": guided + window,
        "success_difference_per_seed": success,
        "success_difference_mean_ci95": ci95(success),
        "episodes_to_80_difference_per_seed": [
            None if a is None or b is None else a - b for a, b in reached
        ],
        "episodes_to_80_difference_mean_ci95": ci95(faster),
    }


def plot_curves(runs: list[dict[str, object]], variants: list[str], out_png: Path) -> None:
    from flightsim.plot import plt

    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(14, 5.5))
    for name in variants:
        mine = [r for r in runs if r["variant"] == name]
        for key, ax in (("moving_success", ax_s), ("returns", ax_r)):
            curves = np.array([r[key] for r in mine])
            if key == "returns":  # smooth the returns like the success rate
                kernel = np.ones(20) / 20
                curves = np.array([np.convolve(c, kernel, mode="valid") for c in curves])
            x = np.arange(1, curves.shape[1] + 1)
            mean = curves.mean(axis=0)
            half = np.nan_to_num([ci95(list(col))[1] for col in curves.T])
            (line,) = ax.plot(x, mean, label=f"{name} (n = {len(mine)})")
            ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.15)
    ax_s.axhline(SUCCESS_TARGET, color="grey", ls="--", lw=1)
    ax_s.set_ylabel("moving success rate")
    ax_r.set_ylabel("episode return (moving mean of 20)")
    for ax in (ax_s, ax_r):
        ax.set_xlabel("training episode")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle("Learners and ablations: mean and 95 % CI over seeds")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
