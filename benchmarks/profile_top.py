"""Where the time goes: the top costs of ``flightsim bench`` or of one env episode, by cProfile.

    python benchmarks/profile_top.py bench [--sim-seconds 30] [--top 15]
    python benchmarks/profile_top.py episode [--seed 0] [--top 15]
    python benchmarks/profile_top.py split [--steps 20000]
    python benchmarks/profile_top.py live [--sim-seconds 30]

Prints the functions with the most time spent in their own body (tottime), with their share
of the whole run and their call counts. ``episode`` flies one seeded episode of the default
scenario with the scripted oracle, as training's guided exploration and evaluation do.
Profiling slows Python down more than JSBSim's C++, so read the shares, not the totals.
cProfile sees Python functions only: with flightsim's compiled kernel, the physics step's
modules show as their callers' own time. FLIGHTSIM_PURE_PYTHON=1 profiles them one by one.
``split``, without a profiler, times a physics step of the hovering pair three ways (the
least of three runs each): whole, JSBSim's two ``run()`` calls alone, and the Python around
them alone (JSBSim's state held still). That bounds what a speed-up of either side can reach.
``live``, without a profiler, runs ``flightsim sitl``'s loop in this process, at a speed-up
no machine keeps, with both vehicles streaming the master's 50 Hz IMU and attitude (to their
UDP ports; no TCP client), and times each part of this process per simulated second against
the physics alone, and the link process's CPU (which packs and sends) beside it. It needs
the SITL's ports free.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import pstats
import sys
import time
from collections.abc import Callable


def bench(sim_seconds: float) -> Callable[[], object]:
    from flightsim.cli import main as flightsim_main

    return lambda: flightsim_main(["bench", "--sim-seconds", str(sim_seconds), "--json"])


def episode(seed: int) -> Callable[[], object]:
    from mav_master.lab.env import MasterSlaveCarryEnv
    from mav_master.policy.policies import ScriptedPolicy

    env = MasterSlaveCarryEnv()

    def fly() -> None:
        obs, _ = env.reset(seed=seed)
        policy = ScriptedPolicy()
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy.act(obs, env.situation()))
            done = terminated or truncated
        env.close()

    return fly


def split(steps: int) -> None:
    from flightsim.cli import _build_world, _parser
    from flightsim.world.scripted_flights import take_off

    def hovering():
        world = _build_world(_parser().parse_args(["bench"]))
        take_off(world, 10.0)
        return world

    def per_step_us(step: Callable[[], object]) -> float:
        """The least of three timings of ``steps`` steps, the first one warming up."""
        best_s = math.inf
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(steps):
                step()
            best_s = min(best_s, time.perf_counter() - start)
        return best_s / steps * 1e6

    whole_us = per_step_us(hovering().step)
    runs = hovering()._runs
    jsbsim_us = per_step_us(lambda: [run() for run in runs])
    python_only = hovering()
    python_only._runs = []
    python_us = per_step_us(python_only.step)
    rate_hz = python_only.config.physics.rate_hz
    ceiling = 1e6 / (rate_hz * jsbsim_us)
    print(f"a physics step ({rate_hz} Hz, two drones and the object), microseconds:")
    print(f"  whole        {whole_us:7.1f}  ({1e6 / (rate_hz * whole_us):.0f}x real time)")
    print(f"  JSBSim alone {jsbsim_us:7.1f}  (the ceiling with no Python: {ceiling:.0f}x)")
    print(f"  Python alone {python_us:7.1f}")
    print(_which_kernel())


def live(sim_seconds: float) -> None:
    import resource

    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from flightsim.config.copter_params import load_parm
    from flightsim.config.world_config import load_world
    from flightsim.sitl.sitl import Sitl
    from flightsim.world.world import World
    from mav_common.protocol import command_long

    totals_s = dict.fromkeys(("specs", "hand over"), 0.0)
    specs = [0]

    def timed(part: str, call: Callable) -> Callable:
        def timed_call(*args: object) -> object:
            start = time.perf_counter()
            out = call(*args)
            totals_s[part] += time.perf_counter() - start
            return out

        return timed_call

    def counted(due: Callable) -> Callable:
        def counted_due(now_s: float) -> list:
            out = due(now_s)
            specs[0] += len(out)
            return out

        return counted_due

    def link_cpu_s() -> float:
        """CPU of the link processes that have ended."""
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    alone = World(load_world(), load_parm())
    start = time.perf_counter()
    alone.run(sim_seconds)
    alone_s = time.perf_counter() - start
    alone.close()
    Sitl(World(load_world(), load_parm()), speedup=1e9).close()
    start_up_s = link_cpu_s()  # a link process's start and stop, without a flight
    sitl = Sitl(World(load_world(), load_parm()), speedup=1e9)
    try:
        for face in sitl.faces:
            for msg_id in (mavlink.MAVLINK_MSG_ID_SCALED_IMU, mavlink.MAVLINK_MSG_ID_ATTITUDE):
                request = command_long(
                    face.sysid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 20_000
                )
                face.handle(request)
            face.due = timed("specs", counted(face.due))
        sitl.link.send = timed("hand over", sitl.link.send)
        start = time.perf_counter()
        sitl.run(sim_seconds)
        whole_s = time.perf_counter() - start
    finally:
        sitl.close()
    link_s = link_cpu_s() - 2 * start_up_s
    parts_s = {
        "the streams' specs": totals_s["specs"],
        "handing them over": totals_s["hand over"],
    }
    parts_s["physics and the loop"] = whole_s - sum(parts_s.values())
    ms = 1e3 / sim_seconds
    print(f"the live loop, ms per simulated second ({specs[0] / sim_seconds:.0f} messages):")
    for part, part_s in parts_s.items():
        print(f"  {part:22s} {part_s * ms:6.2f}")
    print(f"  {'whole':22s} {whole_s * ms:6.2f}  ({sim_seconds / whole_s:.0f}x real time)")
    print(f"  {'the physics alone':22s} {alone_s * ms:6.2f}  ({sim_seconds / alone_s:.0f}x)")
    print(f"  {'the link process, CPU':22s} {link_s * ms:6.2f}  (packing and sending)")
    print(_which_kernel())


def _which_kernel() -> str:
    from flightsim import kernel

    return f"(the {kernel.name()} kernel)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["bench", "episode", "split", "live"])
    parser.add_argument("--sim-seconds", type=float, default=30.0, help="for bench and live")
    parser.add_argument("--seed", type=int, default=0, help="for episode")
    parser.add_argument("--top", type=int, default=15, help="rows to print")
    parser.add_argument("--steps", type=int, default=20000, help="for split")
    args = parser.parse_args(argv)
    if args.what == "split":
        split(args.steps)
        return 0
    if args.what == "live":
        live(args.sim_seconds)
        return 0
    run = bench(args.sim_seconds) if args.what == "bench" else episode(args.seed)
    profile = cProfile.Profile()
    profile.runcall(run)
    stats = pstats.Stats(profile)
    total = stats.total_tt
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[: args.top]
    print(f"{'own s':>8} {'share':>6} {'calls':>10}  function")
    for (path, line, name), (_, calls, own, _, _) in rows:
        where = f"{path.rsplit('/', 2)[-2:][-1]}:{line}" if line else path
        print(f"{own:8.3f} {100 * own / total:5.1f}% {calls:10d}  {name} ({where})")
    print(f"{total:8.3f} 100.0%              total")
    print(_which_kernel())
    return 0


if __name__ == "__main__":
    sys.exit(main())
