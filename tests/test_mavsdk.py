"""MAVSDK 4 (the native Python binding) flies `flightsim sitl` as it flies ArduCopter SITL:
health, arm, take off, go to a place, a mission in AUTO, RTL and the landing, each checked
against the truth log. Waits run on the vehicle's clock, read by a second client."""

from __future__ import annotations

import csv
import math
import time

import pytest
from mav_client import SimLink, WaitTimeoutError
from processes import INSTANCE
from processes import sitl as start_sitl
from pymavlink.dialects.v20 import ardupilotmega as mavlink

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.failure.failure import Failure, FailureType, FailureUnit  # noqa: E402
from mavsdk.plugins.mission.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import Telemetry  # noqa: E402

from flightsim.sitl.link import tcp_port  # noqa: E402

ALT_M = 10.0
GOTO_NE_M = (20.0, 0.0)
# The mission's waypoints, north and east of home (m). MAVSDK's Mission plugin puts no home
# item first, and ArduPilot takes item 0 as home, so a plan for ArduPilot starts with one.
WAYPOINTS_NE_M = [(30.0, 0.0), (30.0, 20.0), (10.0, 20.0), (10.0, 0.0)]
RTL_ALT_M = 15.0  # copter.parm's RTL_ALT


class Clock:
    """Waits on the vehicle's simulated clock, read from a pymavlink client beside MAVSDK."""

    def __init__(self) -> None:
        self.link = SimLink(1)
        self.link.wait_message("HEARTBEAT", 5.0)

    def wait(self, done, timeout_s: float, what: str) -> float:
        """Wait until ``done()``; the vehicle's time once it was seen to be done (read after
        MAVSDK saw it, since MAVSDK reads the stream on its own and may be ahead)."""
        link = self.link
        link.drain()
        start = link.sim_time_s
        wall_deadline = time.monotonic() + 120.0
        while not done():
            time.sleep(0.02)
            link.drain()
            if link.sim_time_s - start > timeout_s or time.monotonic() > wall_deadline:
                raise WaitTimeoutError(f"timed out after {timeout_s:g} s (sim) waiting for {what}")
        link.wait_message("ATTITUDE", 5.0)  # stamped, and sent after the drain: the present
        return link.sim_time_s


def _truth(path) -> list[dict[str, float]]:
    with open(path, newline="") as fh:
        return [
            {
                k: float(v)
                for k, v in row.items()
                if k in ("t_s", "v1_n_m", "v1_e_m", "v1_d_m", "v1_armed")
            }
            for row in csv.DictReader(fh)
        ]


def _closest_m(rows: list[dict[str, float]], n: float, e: float, d: float) -> float:
    return min(math.dist((r["v1_n_m"], r["v1_e_m"], r["v1_d_m"]), (n, e, d)) for r in rows)


@pytest.mark.slow
def test_mavsdk_goes_to_a_place_flies_a_mission_in_auto_returns_and_lands(tmp_path) -> None:
    sitl = start_sitl(tmp_path, "--vehicles", "1")
    system = None
    clock = Clock()
    try:
        sdk = mavsdk.Mavsdk(
            mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        )
        address = f"tcpout://127.0.0.1:{tcp_port(0, INSTANCE)}"
        assert sdk.add_any_connection(address) == mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(10.0)
        assert system is not None and system.autopilot_type() == mavsdk.Autopilot.ARDUPILOT
        telemetry, action, mission = Telemetry(system), Action(system), Mission(system)

        clock.wait(telemetry.health_all_ok, 30.0, "health_all_ok")
        assert telemetry.health().is_armable
        action.arm()
        action.set_takeoff_altitude(ALT_M)
        action.takeoff()
        clock.wait(lambda: telemetry.position().relative_altitude_m > ALT_M - 0.3, 30.0, "10 m")

        home = telemetry.home()
        m_per_deg_lat = 6_378_137.0 * math.pi / 180.0
        m_per_deg_lon = m_per_deg_lat * math.cos(math.radians(home.latitude_deg))

        def lat_lon(n: float, e: float) -> tuple[float, float]:
            return home.latitude_deg + n / m_per_deg_lat, home.longitude_deg + e / m_per_deg_lon

        lat, lon = lat_lon(*GOTO_NE_M)
        action.goto_location(lat, lon, home.absolute_altitude_m + ALT_M, float("nan"))
        t_goto = clock.wait(
            lambda: abs(telemetry.position().latitude_deg - lat) * m_per_deg_lat < 0.5,
            60.0,
            "the goto",
        )

        items = [
            MissionItem(
                latitude_deg=wp_lat,
                longitude_deg=wp_lon,
                relative_altitude_m=ALT_M,
                speed_m_s=5.0,
                is_fly_through=False,
                acceptance_radius_m=1.0,
            )
            for wp_lat, wp_lon in [lat_lon(0, 0)] + [lat_lon(n, e) for n, e in WAYPOINTS_NE_M]
        ]
        mission.upload_mission(MissionPlan(items))
        mission.start_mission()
        t_auto = clock.link.sim_time_s
        t_done = clock.wait(mission.is_mission_finished, 120.0, "the mission to finish")
        progress = mission.mission_progress()
        assert (progress.current, progress.total) == (len(items), len(items))

        action.return_to_launch()
        # Armed comes from HEARTBEAT and in-air from EXTENDED_SYS_STATE, each at 1 Hz: MAVSDK
        # may see the disarm up to a second before the landed state, so wait for both.
        clock.wait(
            lambda: not telemetry.armed() and not telemetry.in_air(),
            180.0,
            "the landing after RTL, disarmed and on the ground",
        )
    finally:
        if system is not None:
            system.destroy()
        clock.link.close()
        code = sitl.stop()
    assert code == 0, sitl.text

    rows = _truth(tmp_path / "truth.csv")
    at_goto = [r for r in rows if t_goto - 1.0 <= r["t_s"] <= t_auto]
    assert _closest_m(at_goto, *GOTO_NE_M, -ALT_M) < 1.0
    in_auto = [r for r in rows if t_auto <= r["t_s"] <= t_done]
    for n, e in WAYPOINTS_NE_M:
        assert _closest_m(in_auto, n, e, -ALT_M) < 1.5, (n, e)
    returning = [r for r in rows if r["t_s"] >= t_done]
    assert -min(r["v1_d_m"] for r in returning) > RTL_ALT_M - 0.5  # climbed to RTL_ALT first
    last = rows[-1]
    assert math.hypot(last["v1_n_m"], last["v1_e_m"]) < 1.5 and last["v1_armed"] == 0
    assert -last["v1_d_m"] < 0.3  # on the ground at home


@pytest.mark.slow
def test_mavsdks_failure_plugin_turns_the_gps_off_and_on(tmp_path) -> None:
    """MAV_CMD_INJECT_FAILURE, as MAVSDK's failure plugin sends it: the GPS off (no fix, seen
    by a second client), then OK again."""
    sitl = start_sitl(tmp_path, "--vehicles", "1")
    system = None
    link = SimLink(1)
    try:
        link.wait_ready_to_arm()
        sdk = mavsdk.Mavsdk(
            mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        )
        assert sdk.add_any_connection(f"tcpout://127.0.0.1:{tcp_port(0, INSTANCE)}") == (
            mavsdk.ConnectionResult.SUCCESS
        )
        system = sdk.first_autopilot(10.0)
        assert system is not None
        failure = Failure(system)
        failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        link.drain()
        link.wait_message("GPS_RAW_INT", 3.0, lambda m: m.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX)
        failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
        link.drain()
        link.wait_message("GPS_RAW_INT", 3.0, lambda m: m.fix_type >= 3)
    finally:
        if system is not None:
            system.destroy()
        link.close()
        code = sitl.stop()
    assert code == 0, sitl.text
