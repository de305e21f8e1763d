"""What one telemetry message costs the SITL: building it from the world, then packing it
into a MAVLink 2 frame, for each message the vehicle streams, in microseconds.

    python benchmarks/encode_cost.py [--repeat 20000] [--json]

The vehicle is a landed pair after its GPS fix, so every message can be built. At a
speed-up of S, a stream at R Hz costs S * R * (build + pack) microseconds per wall second.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.copter_params import load_parm
from flightsim.mavlink_vehicle import MavlinkVehicle
from flightsim.telemetry import DEFAULT_INTERVALS_S
from flightsim.world import World
from flightsim.world_config import load_world
from mav_common.protocol import pack_frame


def _per_call_us(call, repeat: int) -> float:
    start = time.perf_counter()
    for _ in range(repeat):
        call()
    return (time.perf_counter() - start) / repeat * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20000, help="calls per figure")
    parser.add_argument("--json", action="store_true", help="print one JSON list")
    args = parser.parse_args(argv)
    world = World(load_world(), load_parm())
    world.run(world.config.gps.fix_delay_s + 1.0)
    face = MavlinkVehicle(world, 0)
    rows = []
    for msg_id in DEFAULT_INTERVALS_S:
        (msg,) = face.build(msg_id)
        rows.append(
            {
                "message": mavlink.mavlink_map[msg_id].msgname,
                "build_us": round(_per_call_us(lambda i=msg_id: face.build(i), args.repeat), 2),
                "pack_us": round(
                    _per_call_us(lambda m=msg: pack_frame(face.mav, m), args.repeat), 2
                ),
            }
        )
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{'message':24s} {'build us':>9s} {'pack us':>9s}")
        for r in rows:
            print(f"{r['message']:24s} {r['build_us']:9.2f} {r['pack_us']:9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
