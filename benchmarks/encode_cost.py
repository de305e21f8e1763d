"""What one telemetry message costs the SITL, in microseconds, for each message the vehicle
streams: its fields read from the world (the physics process's share), then the pymavlink
message built from them and packed into a MAVLink 2 frame (the link process's share).

    python benchmarks/encode_cost.py [--repeat 20000] [--json]

The vehicle is a landed pair after its GPS fix, so every message can be built. At a
speed-up of S, a stream at R Hz costs S * R * fields microseconds per wall second of the
physics process, and S * R * (encode + pack) of the link process.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.copter_params import load_parm
from flightsim.config.world_config import load_world
from flightsim.mavlink.mavlink_vehicle import MavlinkVehicle
from flightsim.mavlink.message_spec import message_of
from flightsim.mavlink.telemetry import DEFAULT_INTERVALS_S
from flightsim.world.world import World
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
        spec = face.telemetry.spec(msg_id)
        msg = message_of(spec)
        calls = {
            "fields_us": lambda i=msg_id: face.telemetry.spec(i),
            "encode_us": lambda s=spec: message_of(s),
            "pack_us": lambda m=msg: pack_frame(face.mav, m),
        }
        row = {"message": mavlink.mavlink_map[msg_id].msgname}
        row.update({k: round(_per_call_us(call, args.repeat), 2) for k, call in calls.items()})
        rows.append(row)
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{'message':24s} {'fields us':>9s} {'encode us':>9s} {'pack us':>9s}")
        for r in rows:
            costs = " ".join(f"{r[k]:9.2f}" for k in ("fields_us", "encode_us", "pack_us"))
            print(f"{r['message']:24s} {costs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
