"""``mav-master eval``: a policy over seeded episodes of the scenario, and where it works.

Each episode is also filed under the Table I distance band of its goal and the 45° sector of
the goal's bearing from the pair's start heading, so that ``by_band`` and ``by_sector`` show
where a policy delivers and where it does not; their counts add up to the totals. Over drawn
worlds (``--randomize``), the wind's speed band, its direction against the flight and the
object's mass file each episode too. Beside a
learned policy, the scripted oracle flies the same seeds, for the ratio of times to goal.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass

from tqdm import tqdm

from flightsim.config.world_config import WorldConfig
from mav_common.geo import wrap_pi
from mav_master.lab.env import GpsGlitch, MasterSlaveCarryEnv
from mav_master.lab.learner_config import LearnerConfig
from mav_master.lab.worlds import WorldDraw, mass_band, wind_band, wind_relative
from mav_master.mission.outcome import Outcome
from mav_master.policy.policies import Policy, ScriptedPolicy
from mav_master.policy.policy_choice import SCRIPTED

EVAL_SEED_STRIDE = 7919  # evaluation episodes are seeded apart from training ones
SECTOR_DEG = 45.0  # sectors of the goal's bearing from the start heading, centred on ahead


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    distance_m: float  # the goal's horizontal distance from home, the pair's start midpoint
    bearing_deg: float  # the goal's bearing from the start heading, right positive
    outcome: Outcome
    time_s: float  # from the end of the take-off to the episode's end
    path_efficiency: float  # straight-line distance over the path flown (truth)
    truth_miss_m: float
    peak_swing_m: float
    dropped: bool
    collided: bool
    goal_from_north_deg: float = 0.0  # the goal's bearing from home, clockwise from north
    world: dict[str, float] | None = None  # the drawn world (worlds.WorldDraw), if drawn
    fault: str | None = None  # the mission error the master aborted on, if any
    off_course_m: float = 0.0  # the true midpoint's farthest from the line, start to goal
    gps_glitch_made: dict[str, float] | None = None  # the env's GpsGlitch, if one was made
    gps_glitches_named: tuple[tuple[int, float, float], ...] = ()  # drone, s into flight, m
    false_gps_glitches: int = 0  # named where none was made
    false_drop: bool = False  # a drop named with the object still on its tethers
    false_pair_fault: bool = False  # a drone's own fault named, none made

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.GOAL


def run_episodes(
    policy: Policy,
    seeds: list[int],
    config: LearnerConfig,
    goal_ned_m: tuple[float, float, float] | None = None,
    progress: bool = False,
    world: WorldConfig | None = None,
    glitches: dict[int, GpsGlitch] | None = None,
) -> list[EpisodeResult]:
    """``policy`` flown once from each of ``seeds`` (over one fixed goal, if given) in
    ``world`` (default: params/world.toml), with the GPS glitch ``glitches`` gives a seed
    made in its episode."""
    base = {"goal_ned_m": goal_ned_m} if goal_ned_m is not None else {}
    glitches = glitches or {}
    env = MasterSlaveCarryEnv(config, world=world, action_mode=policy.action_mode)
    results = []
    for seed in tqdm(seeds, disable=not progress, unit="ep", desc=policy.name):
        glitch = glitches.get(seed)
        options = {**base, "gps_glitch": glitch} if glitch else base
        obs, info = env.reset(seed=seed, options=options)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, env.situation()))
            done = terminated or truncated
        dn, de = info["goal_ned_m"][:2]
        goal_from_north_rad = math.atan2(de, dn)
        kinds = [kind for _, kind, _ in info["events"]]
        results.append(
            EpisodeResult(
                seed,
                math.hypot(dn, de),
                math.degrees(wrap_pi(goal_from_north_rad - math.radians(env.heading_deg))),
                Outcome(info["outcome"]),
                info["time_s"],
                min(info["straight_m"] / max(info["path_m"], 1e-9), 1.0),
                info["truth_distance_m"],
                info["peak_swing_m"],
                "payload_dropped" in kinds,
                any(k in kinds for k in ("drone_collision", "payload_touch", "drone_ground")),
                math.degrees(goal_from_north_rad) % 360.0,
                info["world"],
                info["fault"],
                info["off_course_m"],
                asdict(glitch) if glitch and info["gps_glitch_made_s"] is not None else None,
                tuple(info["gps_glitches_named"]),
                info["false_gps_glitches"],
                info["false_drop"],
                info["false_pair_fault"],
            )
        )
    return results


def summarise(episodes: list[EpisodeResult]) -> dict[str, object]:
    """Success, time to goal, path efficiency and truth miss (over the successful episodes),
    swing, drops and collisions, and the count of each outcome."""
    won = [e for e in episodes if e.success]

    def mean(values: list[float]) -> float:
        return statistics.fmean(values) if values else math.nan

    outcomes = [e.outcome for e in episodes]
    return {
        "episodes": len(episodes),
        "successes": len(won),
        "success_rate": len(won) / len(episodes) if episodes else math.nan,
        "mean_time_to_goal_s": mean([e.time_s for e in won]),
        "path_efficiency": mean([e.path_efficiency for e in won]),
        "mean_truth_miss_m": mean([e.truth_miss_m for e in won]),
        "peak_swing_m": max((e.peak_swing_m for e in episodes), default=math.nan),
        "mean_peak_swing_m": mean([e.peak_swing_m for e in episodes]),
        "drops": sum(e.dropped for e in episodes),
        "collisions": sum(e.collided for e in episodes),
        "outcomes": {o.value: outcomes.count(o) for o in sorted(set(outcomes))},
        "false_alarms": false_alarms(episodes),
    }


def false_alarms(episodes: list[EpisodeResult]) -> dict[str, int]:
    """What the master named that the env did not make: GPS glitches, drops with the object
    on its tethers, pair faults; and the position faults, which no episode makes."""
    return {
        "gps_glitches": sum(e.false_gps_glitches for e in episodes),
        "drops": sum(e.false_drop for e in episodes),
        "position_faults": sum(e.outcome == Outcome.POSITION_FAULT for e in episodes),
        "pair_faults": sum(e.false_pair_fault for e in episodes),
    }


def band_edges_m(config: LearnerConfig) -> list[float]:
    """Table I's bands (§II.B.3): 0, 5, 10, ..., 35 m, then beyond."""
    return [0.0, *config.reward.band_d_max_m, math.inf]


def band_label(low: float, high: float) -> str:
    return f"{low:g}-{high:g} m" if math.isfinite(high) else f">{low:g} m"


def sector_of(bearing_deg: float) -> float:
    """The centre of the 45° sector ``bearing_deg`` falls in: 0 ahead, 90 right, 180 behind."""
    centre = SECTOR_DEG * round(bearing_deg / SECTOR_DEG)
    return 180.0 if abs(centre) == 180.0 else centre + 0.0


def by_band(episodes: list[EpisodeResult], config: LearnerConfig) -> list[dict[str, object]]:
    edges = band_edges_m(config)
    rows = []
    for low, high in zip(edges, edges[1:], strict=False):
        inside = [e for e in episodes if low <= e.distance_m < high]
        if inside:
            rows.append({"band": band_label(low, high), **summarise(inside)})
    return rows


def by_sector(episodes: list[EpisodeResult]) -> list[dict[str, object]]:
    sectors = round(360.0 / SECTOR_DEG)
    centres = [SECTOR_DEG * k for k in range(1 - sectors // 2, sectors // 2 + 1)]  # to 180
    rows = []
    for centre in centres:
        inside = [e for e in episodes if sector_of(e.bearing_deg) == centre]
        if inside:
            rows.append({"sector_deg": centre, **summarise(inside)})
    return rows


def by_condition(
    episodes: list[EpisodeResult], oracle: list[EpisodeResult] | None = None
) -> dict[str, list[dict[str, object]]]:
    """Over drawn worlds: the summary by wind-speed band, by the wind's direction against
    the flight to the goal (head, tail, cross) and by object mass, each row with the oracle's
    success on the same seeds beside it (``oracle``: its episodes, in the same order). Each
    table's counts add up to the totals. Empty when no episode's world was drawn."""
    drawn = [(i, e, WorldDraw(**e.world)) for i, e in enumerate(episodes) if e.world]
    if not drawn:
        return {}
    keys = {
        "by_wind_band": lambda e, w: wind_band(w.wind_speed_mps),
        "by_wind_relative": lambda e, w: wind_relative(w, e.goal_from_north_deg),
        "by_mass": lambda e, w: mass_band(w.mass_kg),
    }
    tables: dict[str, list[dict[str, object]]] = {}
    for table, key in keys.items():
        rows = []
        for label in sorted({key(e, w) for _, e, w in drawn}):
            inside = [(i, e) for i, e, w in drawn if key(e, w) == label]
            row = {"condition": label, **summarise([e for _, e in inside])}
            if oracle is not None:
                row["oracle_success_rate"] = summarise([oracle[i] for i, _ in inside])[
                    "success_rate"
                ]
            rows.append(row)
        tables[table] = rows
    return tables


def time_vs_oracle(episodes: list[EpisodeResult], oracle: list[EpisodeResult]) -> float:
    """The policy's total time to goal over the oracle's, on the seeds both delivered on."""
    pairs = [(e, o) for e, o in zip(episodes, oracle, strict=True) if e.success and o.success]
    if not pairs:
        return math.nan
    return sum(e.time_s for e, _ in pairs) / sum(o.time_s for _, o in pairs)


def evaluation_seeds(seed: int, episodes: int) -> list[int]:
    return [seed * EVAL_SEED_STRIDE + k for k in range(episodes)]


def evaluate(
    policy: Policy,
    episodes: int,
    seed: int,
    config: LearnerConfig,
    progress: bool = False,
    goal_ned_m: tuple[float, float, float] | None = None,
    oracle: bool = True,
    world: WorldConfig | None = None,
) -> dict[str, object]:
    """The summary of ``policy`` over seeded episodes, its ``by_band`` and ``by_sector``
    tables (over drawn worlds, ``by_condition``'s too), and (``oracle``, for a policy other
    than the oracle) its time against the scripted oracle's on the same seeds.
    ``"episode_results"`` holds each episode."""
    seeds = evaluation_seeds(seed, episodes)
    results = run_episodes(policy, seeds, config, goal_ned_m, progress, world)
    report: dict[str, object] = {
        "policy": policy.name,
        "seed": seed,
        **summarise(results),
        "by_band": by_band(results, config),
        "by_sector": by_sector(results),
    }
    reference = None
    if oracle and policy.name != SCRIPTED:
        reference = run_episodes(ScriptedPolicy(), seeds, config, goal_ned_m, progress, world)
        oracle_summary = summarise(reference)
        report["oracle_success_rate"] = oracle_summary["success_rate"]
        report["oracle_mean_time_to_goal_s"] = oracle_summary["mean_time_to_goal_s"]
        report["time_vs_oracle"] = time_vs_oracle(results, reference)
    report.update(by_condition(results, reference))
    report["episode_results"] = [asdict(e) for e in results]
    return report
