"""How closely ``flightsim sitl --speedup N`` keeps to N x the wall clock.

Starts the SITL, listens on vehicle 1's TCP port for ATTITUDE messages, and compares the
simulated time they carry (time_boot_ms) with the wall time over the run.

    python benchmarks/sitl_clock.py [--speedup 1] [--seconds 60]
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time

from pymavlink import mavutil


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--seconds", type=float, default=60.0, help="wall seconds to measure")
    args = parser.parse_args(argv)
    sitl = subprocess.Popen(
        [sys.executable, "-m", "flightsim.cli", "sitl", "--speedup", str(args.speedup)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        for line in sitl.stdout:
            if line.startswith("running at"):
                break
        conn = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=255)

        def sample() -> tuple[float, float]:
            msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=5)
            return time.monotonic(), msg.time_boot_ms / 1000.0

        wall0, sim0 = sample()
        while time.monotonic() < wall0 + args.seconds:
            wall1, sim1 = sample()
        ratio = (sim1 - sim0) / (wall1 - wall0)
        result = {
            "speedup": args.speedup,
            "wall_seconds": wall1 - wall0,
            "sim_seconds": sim1 - sim0,
            "achieved_speedup": ratio,
            "error_percent": 100.0 * (ratio / args.speedup - 1.0),
        }
        print(json.dumps(result))
    finally:
        sitl.send_signal(signal.SIGINT)
        sitl.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
