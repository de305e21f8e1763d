"""Two drones on one object are one aircraft: each single-drone fault, made while carrying,
ends with both drones disarmed on the ground near each other and the object set down, all
read from the truth log of a whole session through the real processes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from processes import INSTANCE
from truth import came_down_together

from flightsim.config.world_config import load_world

FAULT_AT_S = 20.0  # simulated: into the carry (the take-off is done by about 12 s)
DOWN_WITHIN_S = 60.0

# Each fault, and what the master says it saw (None: the master is the one that died).
FAULTS = {
    "slave-dies": (f"{FAULT_AT_S:g}:slave-dies:2", "radio link to drone 2 lost"),
    "master-dies": (f"{FAULT_AT_S:g}:master-dies:1", None),
    "gcs-rtl": (f"{FAULT_AT_S:g}:gcs-rtl:2", "drone 2 switched to RTL, not by the master"),
    "low-battery": (f"{FAULT_AT_S:g}:low-battery:2", "drone 2 switched to RTL (Battery 1 is low"),
    "gps-off-1": (f"{FAULT_AT_S:g}:gps-off:1", "drone 1 lost its GPS fix"),
    "gps-off-2": (f"{FAULT_AT_S:g}:gps-off:2", "drone 2 lost its GPS fix"),
    "motor-2": (f"{FAULT_AT_S:g}:motor=0.6:2", "drone 2 has a weak motor: motor 1"),
}


@pytest.mark.slow
@pytest.mark.parametrize(("fault", "seen"), list(FAULTS.values()), ids=list(FAULTS))
def test_one_drones_fault_brings_both_down_with_the_object_set_down(
    tmp_path, fault: str, seen: str | None
) -> None:
    out = tmp_path / "run"
    args = [sys.executable, "-m", "mav_master.cli", "session", "--policy", "scripted"]
    args += ["--speedup", "20", "--goal", "30,0", "--instance", str(INSTANCE)]
    done = subprocess.run(
        [*args, "--fault", fault, "--out", str(out)], capture_output=True, text=True, timeout=400
    )
    assert done.returncode == 3, done.stdout + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["faults"] == [fault] and len(summary["faults_made"]) == 1, summary
    assert summary["object_state"] == "set down"
    log = came_down_together(out / "truth.csv")
    made_at_s = float(summary["faults_made"][0].split()[2])
    # The world waits for the session while a fault is to make (its LAG_S at most,
    # plus a TIMESYNC request's period), however busy the machine.
    assert FAULT_AT_S <= made_at_s < FAULT_AT_S + 1.0
    after = [r for r in log if float(r["t_s"]) >= made_at_s]
    armed = [r for r in after if r["v1_armed"] == "1" or r["v2_armed"] == "1"]
    assert armed and float(armed[-1]["t_s"]) - made_at_s <= DOWN_WITHIN_S
    peak_n = max(max(float(r["tension1_n"]), float(r["tension2_n"])) for r in after)
    assert peak_n < load_world().payload.tension_limit_n
    # The master names what it saw, unless it was the one that died.
    if seen is not None:
        master = json.loads((out / "master.json").read_text())
        assert master["delivered"] is False and seen in master["aborted"], master["aborted"]
