"""What each link of a flown session carried, in bytes a second of the drones' clock, each way:
the master's wire to its autopilot, the slave's to its own, and the radio between them, against
what a 57600-baud link carries (5,760 B/s).

    python benchmarks/link_budget.py RUN_DIR [--json]

RUN_DIR is a session's folder (``mav-master session --out RUN_DIR``), or any folder holding
the companions' tlogs (``master-autopilot.tlog``, ``slave-autopilot.tlog``,
``slave-radio.tlog``, alone or under ``tlogs/``). Each frame is counted whole, as it went on
the wire (signature included). The span is the drones' own time_boot_ms, first to last, so a
session at any speed-up reads as flown at 1x.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from pymavlink import mavutil

from mav_common.protocol import AUTOPILOT_COMPID

UART_57600_BYTES_PER_S = 5760.0
# Each log, the link it records, and how a frame's sender names its direction.
LINKS = {
    "master-autopilot.tlog": ("master wire", "from autopilot 1", "to autopilot 1"),
    "slave-autopilot.tlog": ("slave wire", "from autopilot 2", "to autopilot 2"),
    "slave-radio.tlog": ("radio", "up (slave to master)", "down (master to slave)"),
}


def link_bytes(path: Path, slave_sysid: int = 2) -> tuple[Counter[str], float]:
    """Bytes each way in one companion tlog, and its span (s) of the drones' clock."""
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    _, first_way, second_way = LINKS[path.name]
    carried: Counter[str] = Counter()
    first_s = last_s = None
    while (msg := log.recv_msg()) is not None:
        if msg.get_type() == "BAD_DATA":
            continue
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if path.name == "slave-radio.tlog":
            first = sender[0] == slave_sysid
        else:
            first = sender[1] == AUTOPILOT_COMPID
        carried[first_way if first else second_way] += len(msg.get_msgbuf())
        boot_ms = getattr(msg, "time_boot_ms", None)
        if first and boot_ms is not None:
            t_s = boot_ms / 1000.0
            first_s = t_s if first_s is None else min(first_s, t_s)
            last_s = t_s if last_s is None else max(last_s, t_s)
    span_s = (last_s - first_s) if first_s is not None and last_s is not None else 0.0
    return carried, span_s


def budget(run_dir: Path) -> list[dict[str, object]]:
    folder = run_dir / "tlogs" if (run_dir / "tlogs").is_dir() else run_dir
    rows = []
    for name, (link, *_) in LINKS.items():
        path = folder / name
        if not path.is_file():
            continue
        carried, span_s = link_bytes(path)
        for way, n in sorted(carried.items()):
            rate = n / span_s if span_s > 0 else None
            rows.append({"link": link, "way": way, "bytes": n, "span_s": span_s, "B_per_s": rate})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a session's run folder, or a folder of tlogs")
    parser.add_argument("--json", action="store_true", help="one JSON object")
    args = parser.parse_args(argv)
    rows = budget(args.run)
    if not rows:
        print(f"link_budget: no companion tlogs in {args.run}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"{'link':12s} {'way':24s} {'B/s':>8s} {'of 57600 baud':>14s}")
    for row in rows:
        rate = row["B_per_s"]
        share = "" if rate is None else f"{100 * rate / UART_57600_BYTES_PER_S:13.0f}%"
        shown = "-" if rate is None else f"{rate:8.0f}"
        print(f"{row['link']:12s} {row['way']:24s} {shown:>8s} {share:>14s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
