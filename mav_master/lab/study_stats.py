"""The convergence study's measures, seed by seed, and the rule that decides each contrast
(docs/results.md, "The convergence study: the plan").

- *faster*: the episodes to the target moving success (a run that never reaches it counts as
  the budget + 1), and the area under the moving-success curve (its mean over the budget);
- *steadier*: the spread across seeds of the episodes to the target (their standard
  deviation), and the largest fall in moving success after the target was first reached.

Each contrast is the first learner less the second, paired by seed: Student's t over the
seeds' differences, and for the spread a paired percentile bootstrap over the seeds. An
interval that excludes zero decides it; one inside ±the equivalence margin says "no
difference that large"; any other is undecided.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np

from mav_master.lab.compare_stats import ci95, episodes_to
from mav_master.lab.study_plan import StudyConfig
from mav_master.lab.variants import Contrast


@dataclass(frozen=True)
class Measure:
    key: str
    what: str
    better: str  # "lower" or "higher": which sign of first less second favours the first
    claim: str  # the word the decision uses: "faster" or "steadier"
    margin_key: str  # the plan's equivalence margin for it


MEASURES = (
    Measure(
        "episodes_to_target", "episodes to the target", "lower", "faster", "equivalence_episodes"
    ),
    Measure(
        "auc", "area under the moving-success curve", "higher", "faster", "equivalence_success"
    ),
    Measure(
        "spread",
        "spread across seeds of the episodes to the target (SD)",
        "lower",
        "steadier",
        "equivalence_episodes",
    ),
    Measure(
        "largest_fall",
        "largest fall after first reaching the target",
        "lower",
        "steadier",
        "equivalence_success",
    ),
)


def largest_fall(moving_success: list[float], reached: int | None) -> float | None:
    """The deepest drop of the moving success below its own running peak, from the episode
    the target was first reached (1-based ``reached``) to the end; None if never reached."""
    if reached is None:
        return None
    peak, fall = -math.inf, 0.0
    for value in moving_success[reached - 1 :]:
        peak = max(peak, value)
        fall = max(fall, peak - value)
    return fall


def run_measures(run: dict[str, object], plan: StudyConfig, window: int) -> dict[str, object]:
    """A run's own measures: when it reached the target, its censored episodes to it, its
    area and its largest fall."""
    curve = run["moving_success"]
    reached = episodes_to(plan.success_target, curve, window, 0)
    return {
        "reached": reached,
        "episodes_to_target": reached if reached is not None else plan.episodes + 1,
        "auc": statistics.fmean(curve),
        "largest_fall": largest_fall(curve, reached),
        "eval_success": run["eval"]["success_rate"],
    }


def decide(mean: float, half: float, margin: float, measure: Measure) -> str:
    """The plan's rule on one contrast's interval: "first", "second", "equivalent" or
    "undecided"."""
    if math.isnan(mean) or math.isnan(half):
        return "undecided"
    low, high = mean - half, mean + half
    if low > 0 or high < 0:
        first_better = (high < 0) == (measure.better == "lower")
        return "first" if first_better else "second"
    if -margin < low and high < margin:
        return "equivalent"
    return "undecided"


def _spread_interval(first: list[float], second: list[float], plan: StudyConfig):
    """SD(first) less SD(second) over the seeds and its paired percentile-bootstrap
    interval, as (difference, half-width around the interval's middle, low, high)."""
    from scipy.stats import bootstrap

    def difference(a, b, axis=-1):
        return np.std(a, ddof=1, axis=axis) - np.std(b, ddof=1, axis=axis)

    value = float(difference(np.array(first), np.array(second)))
    result = bootstrap(
        (first, second),
        difference,
        paired=True,
        vectorized=True,
        n_resamples=plan.bootstrap_resamples,
        method="percentile",
        rng=np.random.default_rng(plan.bootstrap_seed),
    )
    low, high = (float(x) for x in result.confidence_interval)
    return value, low, high


def contrast_measures(
    contrast: Contrast, measures: dict[str, dict[int, dict[str, object]]], plan: StudyConfig
) -> dict[str, object]:
    """One contrast over the seeds both learners finished: each measure's per-seed
    differences, its interval and the plan's decision."""
    first, second = measures[contrast.first], measures[contrast.second]
    seeds = sorted(set(first) & set(second))
    rows: dict[str, object] = {}
    for m in MEASURES:
        margin = getattr(plan, m.margin_key)
        if m.key == "spread":
            a = [first[s]["episodes_to_target"] for s in seeds]
            b = [second[s]["episodes_to_target"] for s in seeds]
            if len(seeds) < 2:
                rows[m.key] = {"seeds": len(seeds), "decision": "undecided"}
                continue
            value, low, high = _spread_interval(a, b, plan)
            middle, half = (low + high) / 2, (high - low) / 2
            rows[m.key] = {
                "seeds": len(seeds),
                "difference": value,
                "interval": [low, high],
                "decision": decide(middle, half, margin, m),
            }
            continue
        pairs = [
            (first[s][m.key], second[s][m.key])
            for s in seeds
            if first[s][m.key] is not None and second[s][m.key] is not None
        ]
        diffs = [float(x - y) for x, y in pairs]
        mean, half = ci95(diffs)
        rows[m.key] = {
            "seeds": len(diffs),
            "difference_per_seed": diffs,
            "difference": mean,
            "interval": [mean - half, mean + half],
            "decision": decide(mean, half, margin, m),
        }
    return {
        "first": contrast.first,
        "second": contrast.second,
        "what": contrast.what,
        "seeds": seeds,
        "measures": rows,
    }


def learner_summary(measures: dict[int, dict[str, object]], plan: StudyConfig):
    """One learner's measures over its finished seeds."""
    rows = list(measures.values())
    reached = [r["reached"] for r in rows if r["reached"] is not None]
    falls = [r["largest_fall"] for r in rows if r["largest_fall"] is not None]
    censored = [r["episodes_to_target"] for r in rows]
    return {
        "seeds": sorted(measures),
        "reached": len(reached),
        "episodes_to_target_mean_ci95": ci95([float(x) for x in censored]),
        "episodes_to_target_sd": statistics.stdev(censored) if len(censored) > 1 else math.nan,
        "auc_mean_ci95": ci95([r["auc"] for r in rows]),
        "largest_fall_mean_ci95": ci95(falls),
        "eval_success_mean_ci95": ci95([r["eval_success"] for r in rows]),
    }


def verdict(decision: str, contrast: dict[str, object], measure: Measure) -> str:
    """The plan's decision in words."""
    if decision == "first":
        return f"{contrast['first']} {measure.claim}"
    if decision == "second":
        return f"{contrast['second']} {measure.claim}"
    if decision == "equivalent":
        return "no difference that large"
    return "undecided"


def study_table(summary: dict[str, object], plan: StudyConfig) -> str:
    """The learners' figures and each contrast's measures, intervals and decisions, as
    Markdown, every number read from ``summary``."""

    def pm(mean_half: list[float], scale: float = 1.0, digits: int = 0) -> str:
        mean, half = mean_half
        if math.isnan(mean):
            return "–"
        text = f"{mean * scale:.{digits}f}"
        return text if math.isnan(half) else f"{text} ± {half * scale:.{digits}f}"

    target = f"{plan.success_target:.0%}"
    lines = [
        f"| learner | seeds | reaching {target} | episodes to {target} (censored at "
        f"{plan.episodes + 1}) | SD of those | area under the curve | largest fall after | "
        "held-out success, % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary["learners"].items():
        lines.append(
            f"| {name} | {len(s['seeds'])} | {s['reached']} "
            f"| {pm(s['episodes_to_target_mean_ci95'])} | {s['episodes_to_target_sd']:.0f} "
            f"| {pm(s['auc_mean_ci95'], 1.0, 3)} | {pm(s['largest_fall_mean_ci95'], 1.0, 3)} "
            f"| {pm(s['eval_success_mean_ci95'], 100.0, 1)} |"
        )
    lines += [
        "",
        "| contrast (first less second) | measure | seeds | difference | 95 % interval | "
        "decision |",
        "|---|---|---|---|---|---|",
    ]
    for c in summary["contrasts"]:
        for m in MEASURES:
            row = c["measures"][m.key]
            digits = 0 if m.margin_key == "equivalence_episodes" else 3
            if "difference" not in row:
                lines.append(
                    f"| {c['first']} − {c['second']} | {m.what} | {row['seeds']} "
                    "| – | – | undecided |"
                )
                continue
            low, high = row["interval"]
            interval = "–" if math.isnan(low) else f"{low:+.{digits}f} to {high:+.{digits}f}"
            lines.append(
                f"| {c['first']} − {c['second']} | {m.what} | {row['seeds']} "
                f"| {row['difference']:+.{digits}f} | {interval} "
                f"| {verdict(row['decision'], c, m)} |"
            )
    return "\n".join(lines) + "\n"
