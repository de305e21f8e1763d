"""``mav-master study``: the convergence study, run by run, resumable across machines.

Each finished run is one small JSON file in the study's folder (``docs/results/study/``):
its learning curves, its held-out evaluation and what it was made with (the learner's
settings, the commit, the machine, the wall time). A run whose file is there is
never trained again; a run killed before its file was written starts again from its
checkpoint in the work folder, if that folder survived, or from its first episode. The
report (``study.json``, ``study-table.md``, ``study-curves.png``) is made from the files
alone, so a fresh clone reproduces it without training.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import platform
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from mav_common.atomic import replace_text
from mav_common.errors import UserError
from mav_master.lab.compare_runs import Job, run_one, settings
from mav_master.lab.learner_config import LearnerConfig
from mav_master.lab.study_plan import StudyConfig
from mav_master.lab.variants import VARIANTS

# A run file's keys that say which run of which plan it is: a file whose values differ from
# the plan's is another study's, and the study refuses to mix it in. So is one whose learner
# settings differ from today's in any setting it records (a setting added since is not in it).
IDENTITY = ("variant", "seed", "episodes", "eval_seed", "eval_episodes")


def run_file(study_dir: Path, variant: str, seed: int) -> Path:
    return study_dir / f"{variant}-seed{seed:02d}.json"


def learner_settings(config: LearnerConfig) -> dict[str, object]:
    """A configured learner's settings by ``section.key``, as JSON gives them back."""
    return settings(json.loads(json.dumps(dataclasses.asdict(config))))


def _commit() -> str | None:
    """The commit of the code that trains, where it runs from a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip()


def planned(plan: StudyConfig, config: LearnerConfig, study_dir: Path, work_dir: Path):
    """Each run of the plan as (job, the learner it starts from, its configured learner's
    settings, its file)."""
    base = dataclasses.replace(
        config, train=dataclasses.replace(config.train, episodes=plan.episodes)
    )
    for seed in plan.seed_list:
        for name in plan.learners:
            job = Job(
                name, seed, work_dir / f"{name}-seed{seed:02d}", plan.episodes, plan.eval_episodes
            )
            learner = learner_settings(VARIANTS[name].configure(base))
            yield job, base, learner, run_file(study_dir, name, seed)


def read_run(path: Path, identity: dict[str, object]) -> dict[str, object]:
    """A finished run's file, checked against the plan's ``identity`` for it."""
    try:
        run = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path} cannot be read ({exc}): move it aside to train it again") from None
    if not isinstance(run, dict) or not all(k in run for k in (*IDENTITY, "learner")):
        raise UserError(f"{path} is not a study run's file: move it aside to train it again")
    differ = [k for k in IDENTITY if run[k] != identity[k]]
    mine = identity["learner"]
    differ += [k for k, v in run["learner"].items() if mine.get(k, v) != v or k not in mine]
    if differ:
        raise UserError(
            f"{path} is a run of another plan or learner configuration ({', '.join(differ)} "
            "differ): use another study folder, or move it aside to train it again"
        )
    return run


def _identity(job: Job, learner: dict[str, object]) -> dict[str, object]:
    return {
        "variant": job.variant,
        "seed": job.seed,
        "episodes": job.episodes,
        "eval_seed": job.eval_seed,
        "eval_episodes": job.eval_episodes,
        "learner": learner,
    }


def _train_one(task: tuple[Job, LearnerConfig, str, Path]) -> dict[str, object]:
    """One run trained (or resumed) and evaluated in a worker, and its file written whole."""
    job, config, learner, path = task
    started = time.time()
    run = run_one((job, config))
    record = {
        **_identity(job, learner),
        "resumed": run["resumed"],
        "train_wall_s": round(float(run["train_wall_s"]), 1),
        "wall_s": round(time.time() - started, 1),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "commit": _commit(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "eval": {k: v for k, v in run["eval"].items() if k not in ("by_band", "by_sector")},
        "moving_success": [round(v, 6) for v in run["moving_success"]],
        "returns": run["returns"],
    }
    replace_text(path, json.dumps(record, indent=None, separators=(",", ":")) + "\n")
    return record


def finished_runs(
    plan: StudyConfig, config: LearnerConfig, study_dir: Path
) -> list[dict[str, object]]:
    """Every run of the plan whose file is in ``study_dir``, checked against the plan."""
    return [
        read_run(path, _identity(job, learner))
        for job, _, learner, path in planned(plan, config, study_dir, Path("."))
        if path.exists()
    ]


def run_study(
    plan: StudyConfig,
    config: LearnerConfig,
    study_dir: Path,
    work_dir: Path,
    workers: int,
    say: Callable[[str], None] = print,
) -> Iterator[dict[str, object]]:
    """Train every run of the plan whose file is missing, ``workers`` at once, yielding each
    run's record as its file lands."""
    tasks = []
    total = 0
    for job, base, learner, path in planned(plan, config, study_dir, work_dir):
        total += 1
        if path.exists():
            read_run(path, _identity(job, learner))  # a foreign file stops the study up front
        else:
            tasks.append((job, base, learner, path))
    study_dir.mkdir(parents=True, exist_ok=True)
    say(
        f"study: {total - len(tasks)} of {total} runs finished in {study_dir}; training "
        f"{len(tasks)} on {workers} workers (work folder {work_dir})"
    )
    if not tasks:
        return
    done = total - len(tasks)
    with multiprocessing.get_context("spawn").Pool(min(workers, len(tasks))) as pool:
        for record in pool.imap_unordered(_train_one, tasks, chunksize=1):
            done += 1
            say(
                f"study: {record['variant']} seed {record['seed']} finished in "
                f"{record['wall_s'] / 60:.1f} min, held-out success "
                f"{record['eval']['success_rate']:.0%}: {done} of {total}"
            )
            yield record


def report(
    plan: StudyConfig, config: LearnerConfig, study_dir: Path, out_dir: Path
) -> dict[str, object]:
    """The study's summary from the run files alone: each learner's measures, each contrast
    decided by the plan's rule; written as ``study.json``, ``study-table.md`` and the
    learning curves ``study-curves.png``."""
    from mav_master.lab.compare_stats import plot_curves
    from mav_master.lab.study_stats import (
        contrast_measures,
        learner_summary,
        run_measures,
        study_table,
    )

    runs = finished_runs(plan, config, study_dir)
    if not runs:
        raise UserError(f"{study_dir} holds no finished run of the plan yet")
    window = config.train.success_window
    measures = {
        name: {r["seed"]: run_measures(r, plan, window) for r in runs if r["variant"] == name}
        for name in plan.learners
    }
    summary = {
        "plan": dataclasses.asdict(plan),
        "success_window": window,
        "runs": len(runs),
        "of": len(plan.learners) * plan.seeds,
        "learners": {name: learner_summary(m, plan) for name, m in measures.items() if m},
        "per_seed": measures,
        "contrasts": [contrast_measures(c, measures, plan) for c in plan.contrasts],
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    replace_text(out_dir / "study.json", json.dumps(summary, indent=1))
    replace_text(out_dir / "study-table.md", study_table(summary, plan))
    shown = [name for name in plan.learners if measures[name]]
    plot_curves(
        runs,
        shown,
        out_dir / "study-curves.png",
        "The convergence study (cf. the paper's Fig. 4): mean and 95 % CI over the seeds",
    )
    return summary
