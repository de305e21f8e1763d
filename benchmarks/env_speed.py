"""How fast ``MasterSlaveCarry-v0`` runs: env steps per second and simulated seconds per wall
second, for one env and for a vector of N env processes (gymnasium's AsyncVectorEnv).

    python benchmarks/env_speed.py [--steps 400] [--workers 1,2] [--json]

Each env flies seeded random actions of the default scenario, from the ground: episodes end
and reset as training's do. Every step is one action period of simulated time; the simulated
seconds counted are those periods, while the wall time also holds each reset's take-off. The
figures
for one and two workers come from the same run on the same machine; their ratio is what a
second core buys training.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium

from mav_master.config import load_master
from mav_master.lab.env import MasterSlaveCarryEnv


def measure(workers: int, steps: int, seed: int) -> dict[str, float]:
    """``steps`` steps of each of ``workers`` envs (one env: no vector, no extra process)."""
    period_s = load_master().actions.period_s
    if workers == 1:
        env = MasterSlaveCarryEnv()
        env.reset(seed=seed)
        env.action_space.seed(seed)
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        wall_s = time.perf_counter() - start
        env.close()
    else:
        envs = gymnasium.vector.AsyncVectorEnv([MasterSlaveCarryEnv] * workers, context="spawn")
        envs.reset(seed=[seed + i for i in range(workers)])
        envs.action_space.seed(seed)
        start = time.perf_counter()
        for _ in range(steps):
            envs.step(envs.action_space.sample())  # finished envs reset themselves
        wall_s = time.perf_counter() - start
        envs.close()
    total = steps * workers
    return {
        "workers": workers,
        "env_steps": total,
        "wall_s": round(wall_s, 3),
        "steps_per_s": round(total / wall_s, 2),
        "sim_s_per_wall_s": round(total * period_s / wall_s, 1),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400, help="steps per env (default 400)")
    parser.add_argument("--workers", default="1,2", help="comma list of env counts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON list")
    args = parser.parse_args(argv)
    results = [measure(int(n), args.steps, args.seed) for n in args.workers.split(",")]
    if args.json:
        print(json.dumps(results))
    else:
        for r in results:
            print(
                f"{r['workers']} worker(s): {r['steps_per_s']:.1f} env steps/s, "
                f"{r['sim_s_per_wall_s']:.0f} simulated s per wall s"
            )
        if len(results) > 1:
            base = results[0]["steps_per_s"]
            ratios = ", ".join(
                f"{r['workers']}: {r['steps_per_s'] / base:.2f}x" for r in results[1:]
            )
            print(f"speed-up over {results[0]['workers']} worker(s): {ratios}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
