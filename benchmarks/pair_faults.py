"""What became of the pair in flown sessions, one line each, from the truth log and the
master's summary: a fault's run measured as one body.

    python benchmarks/pair_faults.py RUN_DIR... [--json]

Each RUN_DIR is a session's folder (``mav-master session --out RUN_DIR``). For each:

- the outcome and the object's last state (the truth's);
- the midpoint's farthest from the straight course, home to goal (the truth's, m);
- with a fault made: from it to both drones disarmed (s), and how far apart they ended;
- what the master named: its GPS glitches (drone, time, size) and why it aborted;
- the peak tether tension (N).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from flightsim.world.truth_log import read_truth
from mav_common.geo import off_segment_m


def off_course_m(t: dict[str, list], goal_ne_m: tuple[float, float]) -> float:
    """The truth midpoint's farthest from the segment home to goal."""
    return max(
        off_segment_m(((n1 + n2) / 2.0, (e1 + e2) / 2.0), (0.0, 0.0), goal_ne_m)
        for n1, n2, e1, e2 in zip(t["v1_n_m"], t["v2_n_m"], t["v1_e_m"], t["v2_e_m"], strict=True)
    )


def summarize(run: Path) -> dict[str, object]:
    summary = json.loads((run / "summary.json").read_text())
    master_path = run / "master.json"
    master = json.loads(master_path.read_text()) if master_path.exists() else {}
    t = read_truth(run / "truth.csv")
    goal = tuple(summary["goal_ne_m"])
    out: dict[str, object] = {
        "run": run.name,
        "outcome": summary["outcome"],
        "object": t["payload_state"][-1],
        "off_course_m": round(off_course_m(t, goal), 2),
        "peak_tension_n": round(max(max(t["tension1_n"]), max(t["tension2_n"])), 1),
        "gps_events": [
            f"drone {e['drone']} {'glitch' if e['glitch'] else 'fits'} {e['t_s']:.1f} s "
            f"{e['off_m']:.1f} m"
            for e in master.get("gps_events", [])
        ],
        "aborted": master.get("aborted"),
    }
    made = summary.get("faults_made") or []
    if made:
        at_s = float(made[0].split()[2])
        armed = [
            k for k in range(len(t["t_s"])) if t["v1_armed"][k] == 1.0 or t["v2_armed"][k] == 1.0
        ]
        last = len(t["t_s"]) - 1
        out["fault_at_s"] = at_s
        out["down_after_s"] = round(t["t_s"][armed[-1]] - at_s, 1) if armed else None
        out["apart_at_end_m"] = round(
            math.hypot(
                t["v1_n_m"][last] - t["v2_n_m"][last], t["v1_e_m"][last] - t["v2_e_m"][last]
            ),
            2,
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    for run in args.runs:
        if not (run / "summary.json").exists() or not (run / "truth.csv").exists():
            print(f"{run}: no summary.json and truth.csv: not a session's folder", file=sys.stderr)
            return 2
        result = summarize(run)
        print(json.dumps(result) if args.json else result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
