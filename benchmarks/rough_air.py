"""The master's checks in rough air (params/rough_air.toml), at scale: the shipped policy over
drawn worlds, clean, and then again with a real GPS glitch made in some of them.

    python benchmarks/rough_air.py [--episodes 1000] [--glitched 200] [--seed 4400]
                                   [--workers 2] [--out FILE.json]

The episodes are ``mav-master eval``'s, seeded from ``--seed`` as it seeds them (never a
training seed of the shipped policy). The clean pass counts the false alarms (GPS glitches
named where none was made, drops named with the object on its tethers, position faults, pair
faults) and the success. The glitched pass flies ``--glitched`` of the same episodes again,
each with its glitch; the episodes left are the clean pass's, as the seeds make them. A
glitch is held to: named on its drone, the pair's true midpoint never more than 5 m off
course, and the pair delivering or coming down together (an abort of the mission).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from multiprocessing import Pool
from pathlib import Path

from mav_master.lab.env import ABORTS
from mav_master.lab.evaluate import EpisodeResult, evaluation_seeds, false_alarms, summarise
from mav_master.lab.learner_config import load_learner
from mav_master.lab.rough_air import fly, glitch_plan, load_rough_air
from mav_master.policy.policy_choice import DEFAULT, load_policy

OFF_COURSE_LIMIT_M = 5.0


def _fly(job: tuple[list[int], dict]) -> list[EpisodeResult]:
    seeds, glitches = job
    learner = load_learner()
    policy = load_policy(DEFAULT, learner.scenario.frame)
    return fly(policy, seeds, learner, load_rough_air(), glitches)


def fly_all(seeds: list[int], glitches: dict, workers: int, label: str) -> list[EpisodeResult]:
    """The episodes of ``seeds`` in chunks over ``workers`` processes, in seed order."""
    chunks = [seeds[k : k + 10] for k in range(0, len(seeds), 10)]
    jobs = [(chunk, {s: glitches[s] for s in chunk if s in glitches}) for chunk in chunks]
    results: list[EpisodeResult] = []
    with Pool(workers) as pool:
        for done in pool.imap(_fly, jobs):
            results.extend(done)
            print(f"{label}: {len(results)} of {len(seeds)} episodes", file=sys.stderr)
    return results


def judge_glitch(episode: EpisodeResult) -> dict[str, object]:
    """One glitched episode against what a glitch is held to."""
    glitch = episode.gps_glitch_made
    named = [t for sysid, t, _ in episode.gps_glitches_named if sysid == glitch["sysid"]]
    named_s = [t - glitch["after_s"] for t in named if t >= glitch["after_s"] - 1e-6]
    return {
        "seed": episode.seed,
        "glitch": glitch,
        "named_after_s": named_s[0] if named_s else None,
        "flown_after_s": episode.time_s - glitch["after_s"],  # the flight's rest, once made
        "off_course_m": episode.off_course_m,
        "outcome": episode.outcome,
        "held": bool(named_s)
        and episode.off_course_m <= OFF_COURSE_LIMIT_M
        and (episode.success or episode.outcome in ABORTS),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--glitched", type=int, default=200)
    parser.add_argument("--seed", type=int, default=4400, help="eval's seed (held out)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="write the whole report here (JSON)")
    args = parser.parse_args(argv)
    seeds = evaluation_seeds(args.seed, args.episodes)
    glitches = glitch_plan(seeds, args.glitched, load_rough_air().glitch, args.seed)
    clean = fly_all(seeds, {}, args.workers, "clean")
    glitched = fly_all(sorted(glitches), glitches, args.workers, "glitched")
    made = [e for e in glitched if e.gps_glitch_made is not None]
    judged = [judge_glitch(e) for e in made]
    report = {
        "seed": args.seed,
        "clean": summarise(clean),
        "glitched": {
            "episodes": len(glitched),
            "made": len(made),  # an episode may end before its glitch is due
            "named": sum(j["named_after_s"] is not None for j in judged),
            "held": sum(j["held"] for j in judged),
            "worst_off_course_m": max((j["off_course_m"] for j in judged), default=0.0),
            "false_alarms": false_alarms(glitched),
            "outcomes": summarise(glitched)["outcomes"],
        },
        "not_held": [j for j in judged if not j["held"]],
    }
    print(json.dumps({k: v for k, v in report.items() if k != "not_held"}, indent=1))
    if args.out:
        report["episodes"] = [asdict(e) for e in clean + glitched]
        args.out.write_text(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
