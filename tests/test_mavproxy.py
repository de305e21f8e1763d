"""A real ground station: MAVProxy fetches parameters, switches to GUIDED, arms, takes off to
10 m and lands, exactly as with ArduCopter SITL."""

from __future__ import annotations

import queue
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
from mav_client import SimLink
from processes import sitl as start_sitl

from flightsim.copter_params import load_parm

MAVPROXY = shutil.which("mavproxy.py") or str(Path(__file__).parents[1] / ".venv/bin/mavproxy.py")


class MavProxy:
    def __init__(self, workdir: Path) -> None:
        self.proc = subprocess.Popen(
            [
                MAVPROXY,
                "--master",
                "tcp:127.0.0.1:5760",
                "--state-basedir",
                str(workdir),
                "--default-modules",
                "cmdlong,param,mode,arm",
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


@pytest.mark.slow
@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy is not installed")
def test_mavproxy_fetches_parameters_takes_off_to_10m_and_lands(tmp_path) -> None:
    sitl = start_sitl(tmp_path, speedup=10.0)
    mavproxy = MavProxy(tmp_path)
    watcher = None
    try:
        mavproxy.expect(f"Received {len(load_parm().names())} parameters")
        watcher = SimLink(5760, 1)  # a second client on the same port, to check on MAVProxy
        watcher.wait_gps_fix()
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
        mavproxy.send("mode LAND")
        mavproxy.expect("Mode LAND", 10)
        watcher.drain()
        watcher.wait_armed(False, 60.0)
        assert watcher.last["GLOBAL_POSITION_INT"].relative_alt < 300  # mm: on the ground
    finally:
        if watcher is not None:
            watcher.close()
        mavproxy.close()
        code, err = sitl.stop(), sitl.text
    assert code == 0, err
