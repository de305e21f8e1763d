"""``mav-master compare``: the paper's claims, measured on named variants.

Each variant (``VARIANTS``) is trained with the same scenario, budget and seeds, then its
final policy is evaluated greedily on held-out seeds. The output is the learning curves of all
variants (mean and 95 % confidence interval over the seeds), the episodes each took to reach
80 % moving success, and the variants set against each other seed by seed (``CONTRASTS``).

The variants are in variants.py, the runs (pool or Ray, and each run's folder) in
compare_runs.py, the statistics, table and plot in compare_stats.py.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from mav_master.lab.compare_runs import Job, run_jobs
from mav_master.lab.compare_stats import (
    SUCCESS_TARGET,
    contrast_of,
    episodes_to,
    plot_curves,
    results_table,
    variant_summary,
)
from mav_master.lab.learner_config import LearnerConfig
from mav_master.lab.variants import CONTRASTS, VARIANTS, guided_episodes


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
                **variant_summary([r for r in runs if r["variant"] == name]),
            }
            for name in variants
        },
        "contrasts": [
            contrast_of(c, runs, window, max(guided[c.first], guided[c.second]))
            for c in CONTRASTS
            if c.first in variants and c.second in variants
        ],
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (out_dir / "table.md").write_text(results_table(summary))
    plot_curves(runs, variants, out_dir / "learning_curves.png")
    return summary
