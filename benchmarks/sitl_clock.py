"""How closely ``flightsim sitl --speedup N`` keeps to N x the wall clock, with both vehicles
streaming what the master asks of them (SCALED_IMU and ATTITUDE at 50 Hz).

Starts the SITL, connects to both vehicles' TCP ports, asks each for the master's streams,
and drains both sockets as fast as they fill. The simulated time is read from the newest
ATTITUDE (time_boot_ms) of vehicle 1 at the start and at the end of the run; the pace is
its change over the wall time between. Only the newest bytes are parsed, so the measuring
client never falls behind the stream it measures.

    python benchmarks/sitl_clock.py [--speedup 1] [--seconds 60] [--rate-hz 50]
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import subprocess
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.sitl.link import PORT_STRIDE, TCP_BASE_PORT

TAIL_BYTES = 4096  # enough for several ATTITUDE frames between the other streams
MASTER_STREAMS = (mavlink.MAVLINK_MSG_ID_SCALED_IMU, mavlink.MAVLINK_MSG_ID_ATTITUDE)


def _drain(sock: socket.socket, tail: bytearray) -> None:
    """Read what the socket holds, keeping the newest TAIL_BYTES in ``tail``."""
    while True:
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return
        if not data:
            raise SystemExit("the SITL closed the connection")
        tail += data
        del tail[:-TAIL_BYTES]


def _newest_sim_s(tail: bytes) -> float | None:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    times = [
        m.time_boot_ms / 1000.0
        for m in parser.parse_buffer(tail) or []
        if m.get_type() == "ATTITUDE"
    ]
    return times[-1] if times else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--seconds", type=float, default=60.0, help="wall seconds to measure")
    parser.add_argument("--rate-hz", type=float, default=50.0, help="the master's stream rate")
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
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        socks, tails = [], []
        for sysid in (1, 2):
            sock = socket.create_connection(
                ("127.0.0.1", TCP_BASE_PORT + PORT_STRIDE * (sysid - 1))
            )
            for msg_id in MASTER_STREAMS:
                command = gcs.command_long_encode(
                    sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                    msg_id, 1e6 / args.rate_hz, 0, 0, 0, 0, 0,
                )  # fmt: skip
                sock.sendall(command.pack(gcs))
            sock.setblocking(False)
            socks.append(sock)
            tails.append(bytearray())

        def sample() -> tuple[float, float]:
            while True:
                for sock, tail in zip(socks, tails, strict=True):
                    _drain(sock, tail)
                sim_s = _newest_sim_s(bytes(tails[0]))
                if sim_s is not None:
                    return time.monotonic(), sim_s
                time.sleep(0.001)

        time.sleep(1.0)  # let the streams start at their new rates
        wall0, sim0 = sample()
        while time.monotonic() < wall0 + args.seconds:
            for sock, tail in zip(socks, tails, strict=True):
                _drain(sock, tail)
            time.sleep(0.002)
        wall1, sim1 = sample()
        ratio = (sim1 - sim0) / (wall1 - wall0)
        result = {
            "speedup": args.speedup,
            "stream_rate_hz": args.rate_hz,
            "wall_seconds": round(wall1 - wall0, 3),
            "sim_seconds": round(sim1 - sim0, 3),
            "achieved_speedup": round(ratio, 2),
            "error_percent": round(100.0 * (ratio / args.speedup - 1.0), 2),
        }
        print(json.dumps(result))
    finally:
        sitl.send_signal(signal.SIGINT)
        sitl.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
