"""A real ground station: MAVProxy fetches parameters, switches to GUIDED, arms, takes off to
10 m and lands; loads a QGC WPL 110 mission and flies it in AUTO; flies to a place in GUIDED,
both ways it knows. Exactly as with ArduCopter SITL."""

from __future__ import annotations

import contextlib
import math
import queue
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
from mav_client import SimLink
from processes import PORTS
from processes import sitl as start_sitl
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.copter_params import load_parm
from flightsim.config.sim_params import SimParams

DEFAULT_MODULES = "cmdlong,param,mode,arm"
MAVPROXY = shutil.which("mavproxy.py") or str(Path(__file__).parents[1] / ".venv/bin/mavproxy.py")


class MavProxy:
    def __init__(self, workdir: Path, modules: str) -> None:
        self.proc = subprocess.Popen(
            [
                MAVPROXY,
                "--master",
                PORTS.autopilot(0),
                "--state-basedir",
                str(workdir),
                "--default-modules",
                modules,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, text: str, wall_timeout_s: float = 60.0) -> str:
        """Wait for an output line containing ``text`` (parameter fetch runs on wall time)."""
        end = time.monotonic() + wall_timeout_s
        seen = []
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                continue
            seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}; it printed:\n{''.join(seen)}")

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=10)


@contextlib.contextmanager
def _flying(tmp_path: Path, *sitl_args: str, speedup: float, modules: str):
    """SITL, and MAVProxy on vehicle 1 with its parameters fetched; a second client on the
    same port (the watcher, with its GPS fix seen) to check on what MAVProxy does. Both
    stop after; SITL must exit cleanly."""
    sitl = start_sitl(tmp_path, *sitl_args, speedup=speedup)
    mavproxy = MavProxy(tmp_path, modules)
    watcher = None
    try:
        mavproxy.expect(f"Received {len(load_parm().names()) + len(SimParams.names())} parameters")
        watcher = SimLink(1, pace=False)  # read now and then, as MAVProxy works
        watcher.wait_ready_to_arm()
        yield mavproxy, watcher
    finally:
        if watcher is not None:
            watcher.close()
        mavproxy.close()
        code, err = sitl.stop(), sitl.text
    assert code == 0, err


def _land(mavproxy: MavProxy, watcher: SimLink) -> None:
    mavproxy.send("mode LAND")
    mavproxy.expect("Mode LAND", 10)
    watcher.drain()
    watcher.wait_armed(False, 60.0)
    assert watcher.last["GLOBAL_POSITION_INT"].relative_alt < 300  # mm: on the ground


@pytest.mark.slow
@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy is not installed")
def test_mavproxy_fetches_parameters_takes_off_to_10m_and_lands(tmp_path) -> None:
    with _flying(tmp_path, speedup=10.0, modules=DEFAULT_MODULES) as (mavproxy, watcher):
        mavproxy.send("mode GUIDED")
        mavproxy.expect("Mode GUIDED", 10)
        watcher.drain()
        watcher.wait_message("HEARTBEAT", 5.0, lambda m: m.custom_mode == 4)
        mavproxy.send("arm throttle")
        mavproxy.expect("ARMED", 10)
        watcher.drain()
        watcher.wait_armed(True, 5.0)
        mavproxy.send("takeoff 10")
        mavproxy.expect("NAV_TAKEOFF: ACCEPTED", 10)
        watcher.drain()
        watcher.wait_altitude(9.5, 10.5, 30.0)
        _land(mavproxy, watcher)


HOME = (-35.363261, 149.165230, 584.0)  # world.toml's home
M_PER_DEG_LAT = 6_378_137.0 * math.pi / 180.0


def _lat_lon(n_m: float, e_m: float) -> tuple[float, float]:
    lon_scale = M_PER_DEG_LAT * math.cos(math.radians(HOME[0]))
    return HOME[0] + n_m / M_PER_DEG_LAT, HOME[1] + e_m / lon_scale


def _wpl(path: Path, waypoints_ne_m: list[tuple[float, float]], alt_m: float) -> None:
    """A QGC WPL 110 file, as Mission Planner saves one: home, a take-off, the waypoints."""
    rows = [(0, 1, 0, 16, *HOME)]
    rows.append((1, 0, 3, 22, 0.0, 0.0, alt_m))
    for k, (n, e) in enumerate(waypoints_ne_m, start=2):
        rows.append((k, 0, 3, 16, *_lat_lon(n, e), alt_m))
    lines = ["QGC WPL 110"]
    for seq, current, frame, cmd, lat, lon, alt in rows:
        fields = [seq, current, frame, cmd, 0, 0, 0, 0, f"{lat:.8f}", f"{lon:.8f}", alt, 1]
        lines.append("\t".join(str(f) for f in fields))
    path.write_text("\n".join(lines) + "\n")


def _near(watcher: SimLink, n_m: float, e_m: float, within_m: float, timeout_s: float) -> None:
    lat, lon = _lat_lon(n_m, e_m)

    def there(m) -> bool:
        dn = (m.lat / 1e7 - lat) * M_PER_DEG_LAT
        de = (m.lon / 1e7 - lon) * M_PER_DEG_LAT * math.cos(math.radians(HOME[0]))
        return math.hypot(dn, de) < within_m

    watcher.drain()
    watcher.wait_message("GLOBAL_POSITION_INT", timeout_s, there)


@pytest.mark.slow
@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy is not installed")
def test_mavproxy_loads_a_mission_flies_it_in_auto_then_flies_to_places_in_guided(
    tmp_path,
) -> None:
    plan = tmp_path / "square.txt"
    waypoints = [(15.0, 0.0), (15.0, 15.0)]
    _wpl(plan, waypoints, 10.0)
    vehicle = ("--vehicles", "1")
    with _flying(tmp_path, *vehicle, speedup=5.0, modules=f"{DEFAULT_MODULES},wp") as (
        mavproxy,
        watcher,
    ):
        for command, said in (
            (f"wp load {plan}", "Sent all 4 waypoints"),
            ("mode GUIDED", "Mode GUIDED"),
            ("arm throttle", "ARMED"),
            ("auto", "Mode AUTO"),  # takes off from the ground: AUTO_OPTIONS bit 1
        ):
            mavproxy.send(command)
            mavproxy.expect(said, 20)
            watcher.drain()  # keeps up, and keeps the last of each message
        reached = watcher.last.get("MISSION_ITEM_REACHED")
        if reached is None or reached.seq != 3:
            watcher.wait_message("MISSION_ITEM_REACHED", 60.0, lambda m: m.seq == 3, fresh=False)
        _near(watcher, *waypoints[-1], 1.5, 5.0)
        mavproxy.send("guided {:.8f} {:.8f} 10".format(*_lat_lon(0.0, 15.0)))  # DO_REPOSITION
        mavproxy.expect("Guided", 10)
        watcher.wait_message("HEARTBEAT", 5.0, lambda m: m.custom_mode == 4)  # GUIDED now
        _near(watcher, 0.0, 15.0, 1.0, 30.0)
        mavproxy.send("set guided_use_reposition 0")  # MISSION_ITEM_INT with current = 2
        mavproxy.send("guided {:.8f} {:.8f} 10".format(*_lat_lon(5.0, 5.0)))
        mavproxy.expect("Guided", 10)
        _near(watcher, 5.0, 5.0, 1.0, 30.0)
        _land(mavproxy, watcher)


@pytest.mark.slow
@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy is not installed")
def test_mavproxy_param_set_sim_gps1_enable_turns_the_gps_off_and_on(tmp_path) -> None:
    """A fault injected as with ArduPilot SITL: ``param set SIM_GPS1_ENABLE 0``, and the GPS
    reports no fix (3 satellites) until it is set to 1 again."""
    with _flying(tmp_path, speedup=10.0, modules=DEFAULT_MODULES) as (mavproxy, watcher):
        mavproxy.send("param set SIM_GPS1_ENABLE 0")
        watcher.drain()
        lost = watcher.wait_message(
            "GPS_RAW_INT", 3.0, lambda m: m.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX
        )
        assert lost.satellites_visible == 3
        mavproxy.send("param set SIM_GPS1_ENABLE 1")
        watcher.drain()
        watcher.wait_message("GPS_RAW_INT", 3.0, lambda m: m.fix_type >= 3)
