"""What choosing and relaying an action costs each companion, in CPU microseconds per step,
on one torch thread after a warm-up: the median, least and most of several repetitions.

    python benchmarks/processing.py [--steps 2000] [--repeats 5] [--json]

- master: one decision (whiten the 14-D state, one forward pass, both setpoints) and both
  setpoints packed and signed;
- slave: one relayed setpoint (parsed with its signature checked, the allow-list and limits,
  packed for the autopilot) and one telemetry message signed up the radio link;
- each drone of an independent pair: whiten its 7-D state, one forward pass.

The networks have learner.toml's hidden sizes; their weights do not change the cost.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
import torch
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.signed_link import signed_forward
from mav_master.config import load_master
from mav_master.lab.ddqn import QNetwork, RunningNorm, greedy_action
from mav_master.lab.learner_config import load_learner
from mav_master.policy.actions import setpoints, wheel_speeds
from mav_slave.config import load_slave
from mav_slave.relay import check


def _signing(sysid: int, compid: int) -> mavlink.MAVLink:
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.signing.secret_key = bytes(32)
    m.signing.sign_outgoing = True
    return m


def steps() -> dict[str, Callable[[], None]]:
    """One step of each kind, ready to time."""
    master_cfg, slave_cfg = load_master(), load_slave()
    hidden = load_learner().ddqn.hidden
    obs = np.random.default_rng(0).normal(size=14).astype(np.float32)
    master_net, master_norm = QNetwork(14, 3, hidden).eval(), RunningNorm(14)
    drone_net, drone_norm = QNetwork(7, 2, hidden).eval(), RunningNorm(7)
    link = master_cfg.link
    master_link = _signing(link.sysid, link.compid)

    def master_step() -> None:
        action = greedy_action(master_net, master_norm, obs)
        for msg in setpoints(wheel_speeds(action, master_cfg.actions), 0.0, 1, 2):
            msg.pack(master_link)

    frame = bytes(setpoints(wheel_speeds(0, master_cfg.actions), 0.0, 1, 2)[1].pack(master_link))
    slave_in = mavlink.MAVLink(None)
    slave_in.signing.secret_key = bytes(32)
    to_autopilot = mavlink.MAVLink(None, srcSystem=link.sysid, srcComponent=link.compid)
    slave_up = _signing(2, 191)
    telemetry = mavlink.MAVLink_attitude_message(0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    telemetry.pack(mavlink.MAVLink(None, srcSystem=2, srcComponent=1))

    def slave_step() -> None:
        slave_in.signing.timestamp = 0  # the same frame again and again: not a replay here
        slave_in.signing.stream_timestamps.clear()
        msg = slave_in.parse_buffer(frame)[0]
        if check(msg, slave_cfg) is None:
            msg.pack(to_autopilot)
        signed_forward(slave_up, telemetry)

    def drone_step() -> None:
        greedy_action(drone_net, drone_norm, obs[7:])

    return {"master": master_step, "slave": slave_step, "independent_drone": drone_step}


def cpu_us(step: Callable[[], None], n: int, repeats: int) -> dict[str, float]:
    """CPU µs per call of ``step``: median, least and most of ``repeats`` runs of ``n``."""
    for _ in range(max(n // 10, 1)):  # warm-up
        step()
    samples = []
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(n):
            step()
        samples.append(1e6 * (time.process_time() - start) / n)
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per repetition")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions per figure")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    figures = {name: cpu_us(step, args.steps, args.repeats) for name, step in steps().items()}
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"{'step':18s} {'median us':>9s} {'least':>7s} {'most':>7s}")
        for name, f in figures.items():
            print(f"{name:18s} {f['median']:9.1f} {f['min']:7.1f} {f['max']:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
