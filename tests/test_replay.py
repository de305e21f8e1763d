"""mav-master replay on tlogs this project did not write, and on damaged ones."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from shared_tlogs import GUIDED, NOFIX, needs_shared_tlogs

from mav_master.cli import main
from mav_master.replay import STATE_COLUMNS

pytestmark = needs_shared_tlogs


def _states(out: Path) -> list[dict[str, str]]:
    with open(out / "states.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_replay_of_an_arducopter_sitl_log(tmp_path, capsys) -> None:
    out = tmp_path / "guided"
    assert main(["replay", str(GUIDED), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "read 10277 frames (0 bad)" in text and "vehicles [1]" in text
    rows = _states(out)
    assert list(rows[0]) == STATE_COLUMNS
    assert len(rows) > 60 and {r["sysid"] for r in rows} == {"1"}
    # The log climbs to about 60 m in GUIDED; z is up from home, d is measured from home.
    heights = [float(r["z_m"]) for r in rows]
    assert 50.0 < max(heights) < 70.0
    top = max(rows, key=lambda r: float(r["z_m"]))
    horizontal = float(top["x_m"]) ** 2 + float(top["y_m"]) ** 2
    assert float(top["d_m"]) ** 2 == pytest.approx(horizontal + float(top["z_m"]) ** 2, rel=1e-3)
    assert (out / "trajectory.png").read_bytes()[:4] == b"\x89PNG"


def test_a_policy_over_logs_that_record_no_goal_asks_for_one(tmp_path, capsys) -> None:
    """Another ground station's log has no master's mission record: no decision is compared
    against a goal that was never flown."""
    argv = ["replay", str(GUIDED), "--policy", "scripted", "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "record no goal" in err and "--goal" in err and "Traceback" not in err


def test_a_log_without_a_gps_fix_ends_with_a_clear_message(tmp_path, capsys) -> None:
    assert main(["replay", str(NOFIX), "--out", str(tmp_path / "nofix")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mav-master: error: no GPS fix in ") and "Traceback" not in err
    assert not (tmp_path / "nofix" / "states.csv").exists()


def test_a_truncated_and_corrupted_log_is_read_as_far_as_it_goes(tmp_path, capsys) -> None:
    data = bytearray(GUIDED.read_bytes())
    for at in range(20_000, 200_000, 20_000):  # flip bytes inside ten frames
        data[at] ^= 0x5A
    data[100_000:100_000] = b"\x00garbage\xfd\xfe" * 10
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(bytes(data[: len(data) * 2 // 3 + 7]))
    out = tmp_path / "damaged"
    assert main(["replay", str(damaged), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    bad = int(text.split("(")[1].split(" bad")[0])
    frames = int(text.split("read ")[1].split(" frames")[0])
    assert 9 <= bad <= 30, text
    assert "truncated" in text
    assert 6000 < frames < 10277 - 9
    assert len(_states(out)) > 30
