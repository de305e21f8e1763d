"""Reading a SITL's truth log (``--truth-log``) in the tests."""

from __future__ import annotations

import csv
import math
from pathlib import Path

NEAR_M = 4.0  # a pair down together ends within this of each other (they start 2 m apart)


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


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
