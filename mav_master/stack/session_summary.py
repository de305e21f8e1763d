"""A session's summary: what the truth log, each process's stats and the SITL's log say."""

from __future__ import annotations

import json
import math
from pathlib import Path

from flightsim.world.truth_log import read_truth


def sitl_faults_made(out_dir: Path) -> list[str]:
    prefix = "fault made: "
    return [line[len(prefix) :] for line in _lines(out_dir / "sitl.log") if line.startswith(prefix)]


def summarise(
    out_dir: Path, goal: tuple[float, ...], outcome: str, codes: dict[str, int]
) -> dict[str, object]:
    summary: dict[str, object] = {"outcome": outcome, "exit_codes": codes, "goal_ne_m": goal[:2]}
    master = _json(out_dir / "master.json")
    slave = _json(out_dir / "slave.json")
    truth_path = out_dir / "truth.csv"
    if truth_path.exists():
        t = read_truth(truth_path)
        flying = [i for i, a in enumerate(t["v1_armed"]) if a == 1.0]
        mid_n = [(a + b) / 2 for a, b in zip(t["v1_n_m"], t["v2_n_m"], strict=True)]
        mid_e = [(a + b) / 2 for a, b in zip(t["v1_e_m"], t["v2_e_m"], strict=True)]
        path = sum(
            math.dist((mid_n[i], mid_e[i]), (mid_n[i + 1], mid_e[i + 1]))
            for i in range(len(mid_n) - 1)
        )
        straight = math.dist((mid_n[0], mid_e[0]), goal[:2])
        carried = [
            i
            for i in range(len(mid_n))
            if t["payload_state"][i] == "attached" and -t["payload_d_m"][i] > 0.5
        ]
        swing = max(
            (
                math.hypot(t["payload_n_m"][i] - mid_n[i], t["payload_e_m"][i] - mid_e[i])
                for i in carried
            ),
            default=None,
        )
        miss = min(
            (
                math.hypot(t["payload_n_m"][i] - goal[0], t["payload_e_m"][i] - goal[1])
                for i in carried
            ),
            default=None,
        )
        summary.update(
            {
                "mission_time_s": (t["t_s"][flying[-1]] - t["t_s"][flying[0]]) if flying else None,
                "path_length_m": path,
                "straight_line_m": straight,
                # Straight line over path means something only for a path that got there.
                "path_efficiency": straight / path if path > 0 and outcome == "delivered" else None,
                "peak_object_swing_m": swing,
                "object_closest_to_goal_m": miss,
                "object_state": t["payload_state"][-1],  # attached, set down or dropped
            }
        )
    # The master cannot see the object; the truth log can: a drop is no delivery.
    summary["success"] = (
        outcome == "delivered"
        and bool(master and master.get("delivered"))
        and summary.get("object_state") != "dropped"
    )
    summary["cpu_per_decision_master_us"] = master.get("cpu_per_decision_us") if master else None
    summary["cpu_per_command_slave_us"] = slave.get("cpu_per_command_us") if slave else None
    # Each companion's CPU by part, per second of its autopilot's clock.
    summary["cpu_master"] = master.get("cpu") if master else None
    summary["cpu_slave"] = slave.get("cpu") if slave else None
    summary["radio_dropped"] = slave.get("dropped") if slave else None
    summary["radio_dropped_master"] = master.get("radio_dropped") if master else None
    summary["radio_channel"] = _json(out_dir / "radio.json")  # what a faulty channel did
    sitl_log = _lines(out_dir / "sitl.log")
    summary["sitl_links"] = [
        line for line in sitl_log if line.startswith("vehicle ") and "dropped" in line
    ]
    # The pace the SITL kept, and how long it waited for the companions (flightsim/sitl/pacing.py).
    summary["sitl_pace"] = next((line for line in sitl_log if line.startswith("pace: ")), None)
    summary["resends"] = master.get("resends") if master else None
    # A drone the master saw leave its control (mav_master/mission/pair_failsafe.py): which,
    # what, when.
    summary["pair_fault"] = master.get("fault") if master else None
    summary["firmware"] = master.get("firmware") if master else None  # ArduCopter's release
    return summary


def _json(path: Path) -> dict[str, object] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _lines(path: Path) -> list[str]:
    try:
        return path.read_text().splitlines()
    except OSError:
        return []
