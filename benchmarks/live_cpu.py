"""CPU of each companion per second of flight, by where it goes, in live sessions.

    python benchmarks/live_cpu.py [--speedup 1] [--min-s 300] [--goals 25,10 -20,15 ...]

Flies ``mav-master session`` (three processes: SITL, the master, the slave) once per goal,
round the goals, until the sessions together cover ``--min-s`` seconds of the autopilots'
clocks, then adds up each companion's CPU account (its ``--stats``: process time by part,
from its first heard autopilot clock to its exit) and prints the per cent of one core each
part took, per second of flight, with the spread over the sessions.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import tempfile
from collections import Counter
from pathlib import Path

from mav_master.cli import main as master_main

GOALS = ("25,10", "-20,15", "10,-28", "-15,-20", "30,0")


def fly(speedup: str, goal: str, run: Path) -> dict[str, dict]:
    session = ["session", "--speedup", speedup, "--goal", goal, "--out", str(run)]
    if master_main(session) != 0:
        raise SystemExit(f"the session to {goal} did not deliver: see {run}")
    summary = json.loads((run / "summary.json").read_text())
    return {"master": summary["cpu_master"], "slave": summary["cpu_slave"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", default="1", help="the sessions' speed-up (default 1)")
    parser.add_argument("--min-s", type=float, default=300.0, help="flight to cover, seconds")
    parser.add_argument("--goals", nargs="+", default=list(GOALS), help="N,E metres each")
    parser.add_argument("--out", type=Path, default=None, help="where the sessions go")
    args = parser.parse_args(argv)
    root = args.out or Path(tempfile.mkdtemp(prefix="live-cpu-"))
    sessions: list[dict[str, dict]] = []
    for k, goal in enumerate(itertools.cycle(args.goals)):
        if sum(s["master"]["span_s"] for s in sessions) >= args.min_s:
            break
        sessions.append(fly(args.speedup, goal, root / f"session-{k}"))
        print(f"session {k} to {goal}: {sessions[-1]['master']['span_s']:.0f} s", flush=True)
    report: dict[str, object] = {"speedup": args.speedup, "sessions": len(sessions)}
    for who in ("master", "slave"):
        accounts = [s[who] for s in sessions]
        span = sum(a["span_s"] for a in accounts)
        parts: Counter[str] = Counter()
        for a in accounts:
            parts.update(a["parts_s"])
        per_session = [a["core_percent"] for a in accounts]
        report[who] = {
            "span_s": span,
            "cpu_s": sum(a["cpu_s"] for a in accounts),
            "core_percent": 100.0 * sum(a["cpu_s"] for a in accounts) / span,
            "core_percent_per_session": {
                "min": min(per_session),
                "median": statistics.median(per_session),
                "max": max(per_session),
            },
            "parts_core_percent": {p: 100.0 * s / span for p, s in parts.most_common()},
        }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
