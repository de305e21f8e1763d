"""Reading a SITL's truth log (``--truth-log``) in the tests."""

from __future__ import annotations

import csv
import math
from pathlib import Path

NEAR_M = 4.0  # a pair down together ends within this of each other (they start 2 m apart)
# The master judges the goal by its EKF's midpoint (d < 0.4 m, Table I), so the truth may lie
# further by the estimate's error: test_estimator bounds that at half the raw GPS's (0.6 m per
# axis), about 0.4 m per drone.
ESTIMATE_ERROR_M = 0.4


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def closest_carried_m(log: list[dict[str, str]], goal_ne_m: tuple[float, float]) -> float:
    """How near the goal the object came while carried (attached and over 1 m up)."""
    return min(
        math.hypot(float(r["payload_n_m"]) - goal_ne_m[0], float(r["payload_e_m"]) - goal_ne_m[1])
        for r in log
        if r["payload_state"] == "attached" and -float(r["payload_d_m"]) > 1.0
    )


def came_down_together(path: Path) -> list[dict[str, str]]:
    """The truth log's rows, once it shows the pair down together: both drones disarmed near
    each other, and the object never dropped: set down if it was ever lifted clear, else set
    down or still where it lay."""
    log = rows(path)
    assert "dropped" not in {r["payload_state"] for r in log}, "the object was dropped"
    last = log[-1]
    assert last["v1_armed"] == "0" and last["v2_armed"] == "0", "a drone is still armed"
    apart = math.dist(
        (float(last["v1_n_m"]), float(last["v1_e_m"])),
        (float(last["v2_n_m"]), float(last["v2_e_m"])),
    )
    assert apart < NEAR_M, f"the drones ended {apart:.1f} m apart"
    lifted = max(-float(r["payload_d_m"]) for r in log) > 0.3
    expected = {"set down"} if lifted else {"set down", "attached"}
    assert last["payload_state"] in expected, last["payload_state"]
    return log
