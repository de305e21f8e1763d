"""The runs of a compare, one per variant and training seed, through a local process pool or
Ray, one CPU each. Each run keeps its own folder: a finished run leaves ``result.json`` and is
read back when the compare is run again (and evaluated again from its policy if the
evaluation settings changed); an unfinished one resumes from its checkpoint. The folder
records the learner configuration its run began with, and a run is never continued or read
back under another one."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import time
from dataclasses import dataclass
from pathlib import Path

from mav_common.atomic import create_dir_whole, replace_text
from mav_common.errors import UserError
from mav_master.lab.learner_config import LearnerConfig
from mav_master.lab.variants import VARIANTS, Variant
from mav_master.policy.policies import Policy

# Run seed s is evaluated on evaluation seed 1000 + s: seeds that no training, tuning or
# other evaluation in docs/results.md has used.
EVAL_SEED_BASE = 1000
RESULT = "result.json"
LEARNER = "learner.json"  # the configuration a run was trained with, as compare gave it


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


def run_one(job_and_config: tuple[Job, LearnerConfig]) -> dict[str, object]:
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
    from mav_master.policy.policy_file import LearnedPolicy

    return LearnedPolicy(job.out_dir / POLICY, config.scenario.frame)


def _read_json(path: Path) -> dict:
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path} cannot be read back ({exc}): use another --work folder") from None
    if not isinstance(value, dict):
        raise UserError(f"{path} does not hold a JSON object: use another --work folder")
    return value


def settings(config: dict) -> dict[str, object]:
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
        text = json.dumps(mine, indent=1, sort_keys=True)
        create_dir_whole(job.out_dir, lambda folder: (folder / LEARNER).write_text(text))
        return
    theirs = _read_json(path)
    if theirs != mine:
        a, b = settings(mine), settings(theirs)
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
            return pool.map(run_one, tasks, chunksize=1)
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
        remote = ray.remote(num_cpus=1, max_retries=0)(run_one)
        return ray.get([remote.remote(task) for task in tasks])
    finally:
        ray.shutdown()
