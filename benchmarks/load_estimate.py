"""The master's estimate of each drone's share of the object against the truth, over flown
sessions, with a plot.

    python benchmarks/load_estimate.py RUN_DIR... [--out FILE.png] [--json]

Each RUN_DIR is a session's folder (``mav-master session --out RUN_DIR``). The estimate is
what the master wrote into its tlog (NAMED_VALUE_FLOAT ``load1_n``, ``load2_n``); the truth is
the truth log's: each tether's tension, times the cosine of its angle from the vertical (the
object's weight each drone carries). Steady flight is every report with both drones above
``--min-height-m`` and the object carried, from 3 s after its lift-off; the truth there is
the mean over the second before each report (the estimate is a filter's). A share's error is
over its truth's mean.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
from pathlib import Path

from pymavlink import mavutil

from flightsim.world.truth_log import read_truth
from mav_common.plot import pyplot
from mav_master.mission.mission_record import LOAD_NAMES

ATTACH_BELOW_CG_M = 0.08  # world.toml's airframe.attach_below_cg_m
SETTLED_AFTER_S = 3.0
TRUTH_WINDOW_S = 1.0


def estimates(run: Path) -> dict[int, list[tuple[float, float]]]:
    """Each drone's (time, share) as the master logged them."""
    log = mavutil.mavlink_connection(str(run / "tlogs" / "master-autopilot.tlog"))
    out: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    while (msg := log.recv_match(type="NAMED_VALUE_FLOAT")) is not None:
        if msg.name in LOAD_NAMES:
            out[LOAD_NAMES.index(msg.name) + 1].append((msg.time_boot_ms / 1e3, msg.value))
    return out


def true_shares(truth: dict[str, list]) -> dict[int, list[float]]:
    """Each drone's true vertical pull (N), row by row."""
    shares: dict[int, list[float]] = {}
    for i in (1, 2):
        rows = []
        for k in range(len(truth["t_s"])):
            dn = truth["payload_n_m"][k] - truth[f"v{i}_n_m"][k]
            de = truth["payload_e_m"][k] - truth[f"v{i}_e_m"][k]
            dd = truth["payload_d_m"][k] - truth[f"v{i}_d_m"][k] - ATTACH_BELOW_CG_M
            length = math.sqrt(dn * dn + de * de + dd * dd) or 1.0
            rows.append(truth[f"tension{i}_n"][k] * dd / length)
        shares[i] = rows
    return shares


def _text(path: Path) -> str:
    return path.read_text() if path.exists() else ""


def compare(run: Path, min_height_m: float) -> dict[str, object]:
    truth = read_truth(run / "truth.csv")
    t = truth["t_s"]
    shares = true_shares(truth)
    lifted = [
        k
        for k in range(len(t))
        if truth["payload_state"][k] == "attached" and -truth["payload_d_m"][k] > 0.05
    ]
    lift_s = t[lifted[0]] if lifted else math.inf
    said = re.search(r"world: object ([0-9.]+ kg)", _text(run / "sitl.log"))
    result: dict[str, object] = {"run": str(run), "object": said.group(1) if said else "?"}
    est = estimates(run)
    for i in (1, 2):
        errors, truths = [], []
        for t_s, value in est[i]:
            k = min(max(0, round(t_s / (t[1] - t[0]))), len(t) - 1)
            window = [j for j in range(max(0, k - 50), k + 1) if t_s - t[j] <= TRUTH_WINDOW_S]
            steady = (
                t_s > lift_s + SETTLED_AFTER_S
                and all(truth["payload_state"][j] == "attached" for j in window)
                and all(-truth[f"v{d}_d_m"][k] > min_height_m for d in (1, 2))
            )
            if steady:
                true_n = statistics.fmean(shares[i][j] for j in window)
                errors.append(value - true_n)
                truths.append(true_n)
        if errors:
            mean_true = statistics.fmean(truths)
            relative = sorted(abs(e) / mean_true for e in errors)
            result[f"drone{i}"] = {
                "reports": len(errors),
                "true_share_n": round(mean_true, 3),
                "bias_n": round(statistics.fmean(errors), 3),
                "median_error": round(statistics.median(relative), 3),
                "p95_error": round(relative[int(0.95 * (len(relative) - 1))], 3),
            }
    result["_series"] = (t, shares, est)
    return result


def plot(results: list[dict[str, object]], out: Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(len(results), 1, figsize=(9, 2.4 * len(results)), squeeze=False)
    for ax, r in zip(axes[:, 0], results, strict=True):
        t, shares, est = r["_series"]
        for i, colour in ((1, "tab:blue"), (2, "tab:orange")):
            ax.plot(t, shares[i], color=colour, lw=0.6, alpha=0.5, label=f"drone {i} truth")
            ax.plot(*zip(*est[i], strict=True), color=colour, lw=1.6, label=f"drone {i} estimate")
        ax.set_ylim(-1.0, max(max(shares[1]), max(shares[2]), 1.0) * 1.3)
        ax.set_ylabel("share, N")
        ax.set_title(f"{Path(r['run']).name}: {r['object']}", fontsize=9)
    axes[-1, 0].set_xlabel("t, s (simulated)")
    axes[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--min-height-m", type=float, default=4.0)
    parser.add_argument("--out", type=Path, default=None, help="the plot (PNG)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    results = []
    for run in args.runs:
        if not (run / "truth.csv").exists():
            print(f"{run}: no truth.csv: not a session's folder", file=sys.stderr)
            return 2
        results.append(compare(run, args.min_height_m))
    for r in results:
        shown = {k: v for k, v in r.items() if not k.startswith("_")}
        print(json.dumps(shown) if args.json else shown)
    if args.out is not None:
        plot(results, args.out)
        print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
