"""A vehicle's state turned non-finite stops the SITL in one sentence, its logs complete, and
the companion on that vehicle's link says that the link has ended."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

from processes import INSTANCE, PORTS, READY_S, make_key, slave
from pymavlink import mavutil

BREAK_AT_S = 4.0
# The SITL, with vehicle 2's tether force given a NaN direction from BREAK_AT_S on (the
# object rests on the ground, so the force's magnitude is 0: 0 times NaN is NaN).
BREAKER = """
import sys
from flightsim import cli
from flightsim.sitl import sitl

hand_over = sitl.Sitl._hand_over


def broken(self):
    if self.world.time_s >= {at_s}:
        self.world.vehicles[1].airframe.fdm["external_reactions/tether/x"] = float("nan")
    hand_over(self)


sitl.Sitl._hand_over = broken
sys.exit(cli.main(sys.argv[1:]))
"""


def test_a_non_finite_state_stops_the_sitl_in_a_sentence_with_its_logs_whole(tmp_path) -> None:
    script = tmp_path / "breaker.py"
    script.write_text(BREAKER.format(at_s=BREAK_AT_S))
    args = ["sitl", "--speedup", "20", "--instance", str(INSTANCE), "--wait"]
    args += ["--tlog", str(tmp_path / "tlogs"), "--truth-log", str(tmp_path / "truth.csv")]
    sim = subprocess.Popen(
        [sys.executable, "-u", str(script), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    relay = slave(tmp_path, make_key(tmp_path))  # vehicle 2's companion
    gcs = mavutil.mavlink_connection(PORTS.autopilot(0))  # and a client on vehicle 1
    gcs.mav.command_long_send(  # asking for a timestamped stream, which its tlog then holds
        1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, 1e5, 0, 0, 0, 0, 0
    )
    try:
        out, err = sim.communicate(timeout=READY_S + 60)
    finally:
        gcs.close()
    assert sim.returncode == 2, (out, err)
    assert "Traceback" not in out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("flightsim: error: vehicle 2's state is no longer finite at t = ")
    assert lines[0].endswith("stopped, the truth log and the tlogs flushed")
    stopped_s = float(lines[0].split("t = ")[1].split(" s")[0])
    assert BREAK_AT_S <= stopped_s < BREAK_AT_S + 0.1
    # The truth log runs to the broken state; vehicle 1's state is finite to the end.
    with open(tmp_path / "truth.csv", newline="") as fh:
        truth = list(csv.DictReader(fh))
    assert float(truth[-1]["t_s"]) >= BREAK_AT_S
    fields = ("n_m", "e_m", "d_m", "vn_mps", "ve_mps", "vd_mps")
    assert all(math.isfinite(float(truth[-1][f"v1_{k}"])) for k in fields)
    assert any(math.isnan(float(truth[-1][f"v2_{k}"])) for k in fields)
    # Each tlog reads to its end, without a torn frame, up to the broken state.
    for name in ("vehicle1", "vehicle2"):
        log = mavutil.mavlink_connection(str(tmp_path / "tlogs" / f"{name}.tlog"))
        last_s = 0.0
        while (msg := log.recv_match()) is not None:
            assert msg.get_type() != "BAD_DATA"
            last_s = max(last_s, getattr(msg, "time_boot_ms", 0) / 1000.0)
        assert last_s > BREAK_AT_S - 1.0
    # The slave sees its autopilot's link end, and says so in a sentence.
    assert relay.wait(READY_S) == 2, relay.text
    assert "mav-slave: error: a link failed: the autopilot link" in relay.text
    assert "closed at the other end" in relay.text and "Traceback" not in relay.text
