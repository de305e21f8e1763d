"""A compare's statistics and reports: 95 % confidence intervals, the episodes to 80 % moving
success, each variant's summary and each contrast's seed-by-seed differences, the results
table and the learning curves."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import numpy as np

from mav_master.lab.variants import Contrast

SUCCESS_TARGET = 0.8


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


def variant_summary(runs: list[dict[str, object]]) -> dict[str, object]:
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


def contrast_of(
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


def plot_curves(
    runs: list[dict[str, object]],
    variants: list[str],
    out_png: Path,
    title: str = "Learners and ablations: mean and 95 % CI over seeds",
) -> None:
    from mav_common.plot import pyplot

    plt = pyplot()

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
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
