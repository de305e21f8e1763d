"""The flightsim command line: the demo flight and the benchmark."""

from __future__ import annotations

import csv
import json

import pytest

from flightsim.cli import main
from flightsim.world.clock import RealTime
from flightsim.world.truth_log import truth_columns


def test_bench_prints_the_real_time_factor_as_json(capsys) -> None:
    assert main(["bench", "--sim-seconds", "20", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["real_time_factor"] > 0
    assert result["sim_seconds"] >= 20.0
    assert result["physics_hz"] >= 200
    assert result["payload_attached"] is True


def test_demo_writes_a_truth_log_and_a_picture(tmp_path, capsys) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    assert "object carried through the box: yes" in capsys.readouterr().out
    assert (out / "track.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "truth.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == truth_columns(2)
    for col in ("t_s", "v1_n_m", "v1_e_m", "v1_d_m", "v2_n_m", "payload_d_m", "payload_state"):
        assert col in rows[0]
    times = [float(r["t_s"]) for r in rows]
    assert min(b - a for a, b in zip(times, times[1:], strict=False)) <= 1.0 / 50 + 1e-6
    # Side by side, 2 m apart, around home at the start; the object between them on the ground.
    first = rows[0]
    assert abs(float(first["v1_e_m"]) + 1.0) < 0.05 and abs(float(first["v2_e_m"]) - 1.0) < 0.05
    assert float(first["payload_d_m"]) == 0.0
    states = [r["payload_state"] for r in rows]
    assert states[0] == "attached" and states[-1] == "set down"  # set down at landing, not dropped
    assert "dropped" not in states
    assert max(-float(r["payload_d_m"]) for r in rows) > 2.0


def test_real_time_clock_paces_to_the_speedup() -> None:
    clock = RealTime(speedup=10.0)
    start = clock.wall_deadline(0.0)
    assert clock.wall_deadline(5.0) - start == pytest.approx(0.5)
