"""mav-master session: the whole mission in one command, and its clean stops."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
import torch
from processes import INSTANCE, still_running
from truth import ESTIMATE_ERROR_M, came_down_together, rows

from flightsim.sitl.link import tcp_port
from mav_master.config import load_master
from mav_master.lab.export import load_torch_policy
from mav_master.policy.policy_choice import SHIPPED_POLICY, load_policy
from mav_master.replay import replay
from mav_master.stack.children import Child

LIFTED_M = 0.1  # the object this far off the ground: lifted
BEHIND = (-26.0, -15.0)  # 30 m from home, 150 deg left of the start heading


def _children(pattern: str) -> list[int]:
    found = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True)
    return [int(p) for p in found.stdout.split()]


def _port_free(port: int) -> bool:
    """Nobody listens on ``port`` (connections left in TIME_WAIT do not count)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize("goal", [None, BEHIND], ids=["default-goal", "30m-behind"])
def test_the_main_job_delivers_and_leaves_a_complete_run_folder(
    tmp_path, goal: tuple[float, float] | None
) -> None:
    """What ``make demo`` runs: the shipped policy to the default goal, and to a goal 30 m
    away behind the pair's start heading (north)."""
    out = tmp_path / "run"
    args = [sys.executable, "-m", "mav_master.cli", "session", "--out", str(out)]
    args += ["--instance", str(INSTANCE)]
    if goal is not None:
        args.append(f"--goal={goal[0]:g},{goal[1]:g}")
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "[flying     ]" in done.stdout and "summary:" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is True and summary["outcome"] == "delivered"
    # The master judges the goal by its estimate, which the truth may differ from.
    assert summary["object_closest_to_goal_m"] < 0.4 + ESTIMATE_ERROR_M
    assert 0.5 < summary["path_efficiency"] <= 1.05
    assert summary["cpu_per_decision_master_us"] > 0 and summary["cpu_per_command_slave_us"] > 0
    assert summary["radio_dropped"] == {}
    assert summary["sitl_pace"].startswith("pace: ") and summary["resends"] >= 0
    for name in ("vehicle1", "vehicle2", "master-autopilot", "master-radio", "slave-autopilot"):
        assert (out / "tlogs" / f"{name}.tlog").stat().st_size > 1000
    assert (out / "truth.csv").exists() and (out / "tracks.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "radio.key").stat().st_mode & 0o777 == 0o600
    assert _port_free(tcp_port(0, INSTANCE)) and _port_free(tcp_port(1, INSTANCE))
    # Replay re-derives the shipped policy's decisions from the master's own two logs, from
    # where the master's estimators started, toward the goal the master recorded in them.
    policy = load_policy("default", "goal-heading")
    config = load_master()
    logs = [out / "tlogs" / f"master-{link}.tlog" for link in ("autopilot", "radio")]
    result = replay(logs, config, tmp_path / "replay", None, policy)
    assert result.goal_recorded and result.compared >= 10 and result.agreement == 1.0, result
    # ... and shows the master's estimate of each drone's share of the object, as it said it.
    with open(tmp_path / "replay" / "loads.csv", newline="") as fh:
        shares = list(csv.DictReader(fh))
    assert result.shares == len(shares) and {r["drone"] for r in shares} == {"1", "2"}
    assert max(float(r["share_n"]) for r in shares) > 1.0  # the object, carried
    north, east, _ = config.mission.goal_ned_m(goal)
    assert result.goal_ne_m == pytest.approx((north, east))
    # The numpy policy that flew and the torch network it was exported from, on each decision.
    _, [(net, norm)] = load_torch_policy(SHIPPED_POLICY.with_suffix(".pt"))
    with torch.no_grad():
        torch_q = net(torch.as_tensor(np.array([norm(o) for o in result.decisions]))).numpy()
    numpy_q = np.array([policy.q_values(o)[0] for o in result.decisions])
    assert np.abs(numpy_q - torch_q).max() < 1e-5
    assert (numpy_q.argmax(axis=1) == torch_q.argmax(axis=1)).all()


@pytest.mark.slow
def test_when_one_process_dies_the_session_stops_the_others(tmp_path) -> None:
    session = Child.start(
        "mav-master session",
        "mav_master.cli",
        [
            "session",
            "--policy",
            "scripted",
            "--speedup",
            "20",
            "--goal",
            "30,0",
            "--out",
            str(tmp_path / "run"),
            "--instance",
            str(INSTANCE),
        ],
    )
    session.wait_for("[flying     ]", 120.0)
    (sitl,) = _children(f"flightsim.cli sitl --speedup 20 --tlog {tmp_path}")
    children = _children(str(tmp_path))  # the SITL's link process, the slave and the master
    os.kill(sitl, signal.SIGKILL)
    assert session.wait(60) != 0
    out = session.text
    assert "died" in out or "abort" in out
    assert still_running(children, limit_s=10.0) == [], "a child outlived the session"
    assert _port_free(tcp_port(0, INSTANCE)) and _port_free(tcp_port(1, INSTANCE))


def _session(out, *extra: str) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "mav_master.cli", "session", "--policy", "scripted"]
    args += ["--instance", str(INSTANCE)]
    return subprocess.run(
        [*args, "--out", str(out), *extra], capture_output=True, text=True, timeout=400
    )


@pytest.mark.slow
def test_a_lossy_slow_radio_link_with_an_outage_still_delivers(tmp_path) -> None:
    """20 % of frames lost each way, 100 ± 30 ms latency, and a 6 s outage mid-flight (past
    the slave's FS_TIMEOUT, so it holds): the commands are re-sent until answered, the master
    holds both through the outage, puts drone 2 back in GUIDED and delivers."""
    out = tmp_path / "run"
    faults = ["--radio-loss", "0.2", "--radio-latency-ms", "100", "--radio-jitter-ms", "30"]
    done = _session(out, *faults, "--radio-outage", "30:6")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "[radio lost ]" in done.stdout and "[radio back ]" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "delivered" and summary["object_closest_to_goal_m"] < 0.4
    channel = summary["radio_channel"]
    assert channel["lost_at_random"]["up"] > 100 and channel["lost_in_outages"]["up"] > 50
    assert 90.0 < channel["mean_delay_ms"]["down"] < 110.0
    slave_log = (out / "slave.log").read_text()
    assert "master silent, holding" in slave_log


@pytest.mark.slow
def test_a_slow_radio_link_takes_both_drones_off_together(tmp_path) -> None:
    """800 ms each way on the radio link: drone 2 hears every command 0.8 s late, so its
    first climb, to the slack tethers' height, starts late; the climb together then holds
    whichever is ahead, and the object lifts off with the two near one height: within the
    hold's gap, and what a climb of 0.75 m/s covers while drone 2's height comes 0.8 s late."""
    out = tmp_path / "run"
    done = _session(out, "--radio-latency-ms", "800", "--goal", "10,0")
    assert done.returncode == 0, done.stdout + done.stderr
    log = rows(out / "truth.csv")
    lift = next(r for r in log if -float(r["payload_d_m"]) > LIFTED_M)
    assert abs(float(lift["v1_d_m"]) - float(lift["v2_d_m"])) < 0.9
    assert "dropped" not in {r["payload_state"] for r in log}


@pytest.mark.slow
def test_a_session_carries_a_heavier_object_through_a_crosswind(tmp_path) -> None:
    """``--object-kg`` and ``--wind`` reach the SITL's world, which says what it flies; the
    pair delivers twice the usual object across a 5 m/s wind and sets it down."""
    out = tmp_path / "run"
    done = _session(out, "--object-kg", "0.8", "--wind", "0,5", "--goal", "20,0")
    assert done.returncode == 0, done.stdout + done.stderr
    sitl_log = (out / "sitl.log").read_text()
    assert "world: object 0.8 kg on 2 m tethers; air moving 0 N, 5 E m/s" in sitl_log
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "delivered"
    came_down_together(out / "truth.csv")


@pytest.mark.slow
def test_an_outage_past_the_land_timeout_lands_both_and_names_it(tmp_path) -> None:
    """30 s without the radio link: both drones land, the object is set down, not dropped,
    and the master exits 3 with a sentence that names the outage."""
    out = tmp_path / "run"
    done = _session(out, "--radio-outage", "30:30")
    assert done.returncode == 1, done.stdout + done.stderr  # the session: not delivered
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and summary["exit_codes"]["mav-master fly"] == 3
    assert "radio link to drone 2 lost: unheard for more than 8 s" in done.stdout
    came_down_together(out / "truth.csv")
    assert summary["object_state"] == "set down"
