"""``mav-master replay`` against pymavlink's own plain parse of the same tlog, in messages/s.

    python benchmarks/replay_speed.py LOG.tlog [LOG.tlog ...]

Both figures come from the same run on the same machine; the ratio is what to compare. The
replay figure covers reading, estimation and states.csv; drawing trajectory.png is timed
apart, since it does not grow with the log.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

from mav_master.config import load_master
from mav_master.replay import replay


def plain_parse(path: Path) -> int:
    log = mavutil.mavlink_connection(str(path))
    count = 0
    while log.recv_match() is not None:
        count += 1
    return count


def best_of(runs: int, work) -> float:  # noqa: ANN001
    best = float("inf")
    for _ in range(runs):
        start = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - start)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", type=Path)
    parser.add_argument("--runs", type=int, default=5, help="best of this many (default 5)")
    args = parser.parse_args(argv)
    config = load_master()
    with tempfile.TemporaryDirectory() as out:
        for path in args.logs:
            messages = plain_parse(path)
            parse_s = best_of(args.runs, lambda p=path: plain_parse(p))
            replay_s = best_of(args.runs, lambda p=path: replay([p], config, Path(out)))
            result = replay([path], config, Path(out))
            plot_s = best_of(1, lambda r=result: r.plot(Path(out) / "trajectory.png"))
            print(
                json.dumps(
                    {
                        "log": path.name,
                        "messages": messages,
                        "pymavlink_parse_msgs_per_s": messages / parse_s,
                        "replay_msgs_per_s": messages / replay_s,
                        "replay_over_parse": parse_s / replay_s,
                        "plot_s": plot_s,
                    }
                )
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
