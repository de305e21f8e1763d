"""Where the time goes: the top costs of ``flightsim bench`` or of one env episode, by cProfile.

    python benchmarks/profile_top.py bench [--sim-seconds 30] [--top 15]
    python benchmarks/profile_top.py episode [--seed 0] [--top 15]

Prints the functions with the most time spent in their own body (tottime), with their share
of the whole run and their call counts. ``episode`` flies one seeded episode of the default
scenario with the scripted oracle, as training's guided exploration and evaluation do.
Profiling slows Python down more than JSBSim's C++, so read the shares, not the totals.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from collections.abc import Callable


def bench(sim_seconds: float) -> Callable[[], object]:
    from flightsim.cli import main as flightsim_main

    return lambda: flightsim_main(["bench", "--sim-seconds", str(sim_seconds), "--json"])


def episode(seed: int) -> Callable[[], object]:
    from mav_master.env import MasterSlaveCarryEnv
    from mav_master.policies import ScriptedPolicy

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["bench", "episode"])
    parser.add_argument("--sim-seconds", type=float, default=30.0, help="for bench")
    parser.add_argument("--seed", type=int, default=0, help="for episode")
    parser.add_argument("--top", type=int, default=15, help="rows to print")
    args = parser.parse_args(argv)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
