"""Latency of the radio link: from the master sending a setpoint for drone 2 to the slave
passing it to its autopilot, in milliseconds (median, 99th percentile, worst).

    python benchmarks/radio_latency.py [--speedup 1] [--goal N,E] [--run DIR]

For the impaired link, fly the session through the faulty channel first and read its folder:
``mav-master session --speedup 1 --radio-loss 0.2 --radio-latency-ms 100 --radio-jitter-ms 30
--out DIR``, then ``--run DIR``.

Flies ``mav-master session`` (or reads the run folder ``--run`` of one already flown) and
pairs each SET_POSITION_TARGET_LOCAL_NED for drone 2 in
``tlogs/master-radio.tlog`` with the first same setpoint in ``tlogs/slave-autopilot.tlog``.
Both companions stamp their tlogs with the wall clock of this one machine, so the difference
is the time on the link and in the slave.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from pymavlink import mavutil

from mav_master.cli import main as master_main

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"
EARLY_S = 0.001  # the master stamps a frame just after sending it: the slave's may come first


def setpoints(tlog: Path, sysid: int) -> list[tuple[float, tuple[float, ...]]]:
    """(wall time s, the setpoint's velocity and yaw rate) of each setpoint for ``sysid``."""
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (msg := log.recv_match(type=SETPOINT)) is not None:
        if msg.target_system == sysid:
            out.append((msg._timestamp, (msg.vx, msg.vy, msg.vz, msg.yaw_rate)))
    return out


def latencies_ms(run: Path, sysid: int = 2) -> list[float]:
    """For each setpoint sent (a run of identical ones counts once, from its first), the
    time to the first copy of it the slave passed on. The master re-sends a decision at
    ``resend_hz``, each with the heading of the moment, so a lost one is not waited for: it
    is left out (the channel's own summary counts the losses). The slave keeps the order."""
    sent = setpoints(run / "tlogs" / "master-radio.tlog", sysid)
    passed = setpoints(run / "tlogs" / "slave-autopilot.tlog", sysid)
    distinct = [sent[i] for i in range(len(sent)) if i == 0 or sent[i][1] != sent[i - 1][1]]
    out, j = [], 0
    for t_sent, values in distinct:
        while j < len(passed) and passed[j][0] < t_sent - EARLY_S:
            j += 1
        k = j
        while k < len(passed) and passed[k][1] != values:
            k += 1
        if k < len(passed):
            out.append(1000.0 * (passed[k][0] - t_sent))
            j = k + 1
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", default="1", help="the session's speed-up (default 1)")
    parser.add_argument("--goal", default="12,6", help="N,E metres from home")
    parser.add_argument("--run", type=Path, default=None, help="a session's run folder")
    args = parser.parse_args(argv)
    run = args.run
    if run is None:
        run = Path(tempfile.mkdtemp(prefix="radio-latency-"))
        session = ["session", "--speedup", args.speedup, "--goal", args.goal, "--out", str(run)]
        if master_main(session) != 0:
            print(f"the session did not deliver: see {run}", file=sys.stderr)
            return 1
    values = sorted(latencies_ms(run))
    if not values:
        print(f"no setpoints for drone 2 in {run}/tlogs", file=sys.stderr)
        return 1
    p99 = values[min(len(values) - 1, round(0.99 * (len(values) - 1)))]
    print(
        json.dumps(
            {
                "run": str(run),
                "setpoints": len(values),
                "median_ms": round(statistics.median(values), 3),
                "p99_ms": round(p99, 3),
                "max_ms": round(values[-1], 3),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
