"""What a ground station gets from `flightsim sitl`, as from ArduCopter SITL, over real sockets
with pymavlink: identity and health, the battery and its failsafe, going places in GUIDED,
RTL, the mission protocol (with pymavlink's mavwp) and AUTO. Waits run on simulated time."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import pytest
from mav_client import SimLink
from processes import sitl as start_sitl
from pymavlink import mavutil, mavwp

from mav_common.protocol import IGNORE_ACC, IGNORE_VEL, IGNORE_YAW, IGNORE_YAW_RATE

ML = mavutil.mavlink
ACCEPTED = ML.MAV_RESULT_ACCEPTED
HOME = (-35.363261, 149.165230, 584.0)  # world.toml's home
M_PER_DEG_LAT = 6_378_137.0 * math.pi / 180.0
M_PER_DEG_LON = M_PER_DEG_LAT * math.cos(math.radians(HOME[0]))
GUIDED, AUTO, RTL, LAND = 4, 3, 6, 9
POSITION_ONLY = IGNORE_VEL | IGNORE_ACC | IGNORE_YAW | IGNORE_YAW_RATE


def lat_lon_e7(n_m: float, e_m: float) -> tuple[int, int]:
    return round((HOME[0] + n_m / M_PER_DEG_LAT) * 1e7), round(
        (HOME[1] + e_m / M_PER_DEG_LON) * 1e7
    )


def ne_of(msg) -> tuple[float, float]:
    """GLOBAL_POSITION_INT as metres north and east of home."""
    return (msg.lat / 1e7 - HOME[0]) * M_PER_DEG_LAT, (msg.lon / 1e7 - HOME[1]) * M_PER_DEG_LON


@pytest.fixture
def sitl(tmp_path):
    proc = start_sitl(tmp_path, "--vehicles", "1")
    yield proc
    proc.stop()


@pytest.fixture
def link(sitl):
    client = SimLink(1)
    client.wait_ready_to_arm()
    yield client
    client.close()


def _truth(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _set_param(link: SimLink, name: str, value: float) -> float:
    link.drain()
    link.conn.mav.param_set_send(1, 1, name.encode(), value, ML.MAV_PARAM_TYPE_REAL32)
    reply = link.wait_message("PARAM_VALUE", 5.0, lambda m: m.param_id == name, fresh=False)
    return reply.param_value


def _fly_to(link: SimLink, n_m: float, e_m: float, alt_m: float) -> None:
    lat, lon = lat_lon_e7(n_m, e_m)
    link.conn.mav.set_position_target_global_int_send(
        0,
        1,
        1,
        ML.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        POSITION_ONLY,
        lat,
        lon,
        alt_m,
        *[0.0] * 8,
    )


def _wait_near(link: SimLink, n_m: float, e_m: float, within_m: float, timeout_s: float):
    return link.wait_message(
        "GLOBAL_POSITION_INT",
        timeout_s,
        lambda m: math.dist(ne_of(m), (n_m, e_m)) < within_m,
    )


def _take_off(link: SimLink, alt_m: float) -> None:
    assert link.set_mode("GUIDED") == ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert link.command(ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == ACCEPTED
    link.wait_altitude(alt_m - 0.3, alt_m + 0.5, 30.0)


def test_identity_clock_and_health_as_arducopter_reports_them(link) -> None:
    assert link.command(ML.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == ACCEPTED
    version = link.wait_message("AUTOPILOT_VERSION", 2.0, fresh=False)
    caps = version.capabilities
    for bit in (
        ML.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        ML.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        ML.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        ML.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        ML.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
        ML.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
    ):
        assert caps & bit, bit
    assert not caps & ML.MAV_PROTOCOL_CAPABILITY_FTP
    assert version.flight_sw_version >> 24 == 4  # an ArduCopter 4.x
    # TIMESYNC: the vehicle's clock in ns, the request's ts1 echoed.
    link.drain()
    link.conn.mav.timesync_send(0, 123456789)
    sync = link.wait_message("TIMESYNC", 2.0, lambda m: m.ts1 == 123456789, fresh=False)
    assert abs(sync.tc1 / 1e9 - link.sim_time_s) < 0.5
    now = link.wait_message("SYSTEM_TIME", 2.0)
    assert abs(now.time_unix_usec / 1e6 - time.time()) < 3600 and now.time_boot_ms > 0
    ekf = link.wait_message("EKF_STATUS_REPORT", 2.0)
    assert ekf.flags == 0x33F  # EKF3's flags with a 3D fix
    status = link.wait_message("SYS_STATUS", 2.0)
    for bit in (ML.MAV_SYS_STATUS_SENSOR_3D_MAG, ML.MAV_SYS_STATUS_SENSOR_GPS):
        assert status.onboard_control_sensors_health & bit
    prearm = ML.MAV_SYS_STATUS_PREARM_CHECK
    assert status.onboard_control_sensors_present & prearm
    assert status.onboard_control_sensors_health & prearm
    assert 12.0 < status.voltage_battery / 1000 < 12.7 and status.battery_remaining == 100
    # The pre-arm bit is healthy exactly when arming would pass.
    assert _set_param(link, "BATT_ARM_VOLT", 13.0) == 13.0
    status = link.wait_message("SYS_STATUS", 2.0)
    assert not status.onboard_control_sensors_health & prearm
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_FAILED
    assert "below minimum arming voltage" in link.last["STATUSTEXT"].text
    assert _set_param(link, "BATT_ARM_VOLT", 0.0) == 0.0
    assert link.wait_message("SYS_STATUS", 2.0).onboard_control_sensors_health & prearm
    # A failsafe action this vehicle cannot take is refused, and the value kept.
    assert _set_param(link, "BATT_FS_LOW_ACT", 3.0) == 0.0


def test_a_low_battery_returns_the_vehicle_home_and_lands_it(link) -> None:
    """BATT_LOW_VOLT above the pack's voltage: after BATT_LOW_TIMER the failsafe warns and,
    with BATT_FS_LOW_ACT = 2, flies RTL; the pack's charge drains with the flight."""
    _take_off(link, 5.0)
    _fly_to(link, 12.0, 0.0, 5.0)
    _wait_near(link, 12.0, 0.0, 1.0, 30.0)
    used_before = link.wait_message("BATTERY_STATUS", 2.0).current_consumed
    assert used_before > 0
    for name, value in (("BATT_LOW_TIMER", 2.0), ("BATT_FS_LOW_ACT", 2.0), ("BATT_LOW_VOLT", 13.0)):
        assert _set_param(link, name, value) == value
    low = link.wait_message(
        "STATUSTEXT", 5.0, lambda m: "Battery 1 is low" in m.text, fresh=False
    )  # 2 s of sim time is a tenth of a second here: read on, not afresh
    assert low.severity == ML.MAV_SEVERITY_WARNING
    beat = link.wait_message("HEARTBEAT", 2.0, lambda m: m.custom_mode == RTL)
    assert beat.system_status == ML.MAV_STATE_CRITICAL
    battery = link.wait_message("BATTERY_STATUS", 2.0)
    assert battery.charge_state == ML.MAV_BATTERY_CHARGE_STATE_LOW
    assert battery.current_consumed > used_before and battery.current_battery > 500  # cA
    status = link.wait_message("SYS_STATUS", 2.0)
    assert not status.onboard_control_sensors_health & ML.MAV_SYS_STATUS_SENSOR_BATTERY
    link.wait_armed(False, 120.0)
    assert math.hypot(*ne_of(link.last["GLOBAL_POSITION_INT"])) < 1.5  # landed at home


def test_going_places_in_guided_changing_speed_and_rtl_at_rtl_alt(sitl, link, tmp_path) -> None:
    _take_off(link, 5.0)
    # DO_CHANGE_SPEED slows the next leg; a speed of 0 changes nothing (FAILED).
    assert link.command(ML.MAV_CMD_DO_CHANGE_SPEED, 1, 0) == ML.MAV_RESULT_FAILED
    assert link.command(ML.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0) == ACCEPTED
    _fly_to(link, 20.0, 0.0, 5.0)
    t_slow = link.sim_time_s
    _wait_near(link, 20.0, 0.0, 1.0, 40.0)
    t_there = link.sim_time_s
    # A terrain frame is dropped: this vehicle has no terrain data.
    lat, lon = lat_lon_e7(0.0, 0.0)
    link.conn.mav.set_position_target_global_int_send(
        0,
        1,
        1,
        ML.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        POSITION_ONLY,
        lat,
        lon,
        5.0,
        *[0.0] * 8,
    )
    link.drain()
    held = link.wait_message("GLOBAL_POSITION_INT", 5.0, lambda m: link.sim_time_s > t_there + 3)
    assert math.dist(ne_of(held), (20.0, 0.0)) < 1.0  # it went nowhere
    # DO_REPOSITION (COMMAND_INT, AMSL): accepted in GUIDED.
    lat, lon = lat_lon_e7(20.0, 15.0)
    link.drain()
    link.conn.mav.command_int_send(
        1,
        1,
        ML.MAV_FRAME_GLOBAL_INT,
        ML.MAV_CMD_DO_REPOSITION,
        0,
        0,
        -1,
        0,
        0,
        0,
        lat,
        lon,
        HOME[2] + 5.0,
    )
    ack = link.wait_message(
        "COMMAND_ACK", 2.0, lambda m: m.command == ML.MAV_CMD_DO_REPOSITION, fresh=False
    )
    assert ack.result == ACCEPTED
    _wait_near(link, 20.0, 15.0, 1.0, 40.0)
    # A fly-here item (MISSION_ITEM_INT, current = 2) is taken in GUIDED, refused elsewhere;
    # the old MISSION_ITEM (degrees as floats) is taken the same way.
    lat, lon = lat_lon_e7(10.0, 20.0)
    link.drain()
    link.conn.mav.mission_item_int_send(
        1, 1, 0, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 2, 0, 0, 0, 0, 0, lat, lon, 5.0
    )
    assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_ACCEPTED
    _wait_near(link, 10.0, 20.0, 1.0, 40.0)
    lat, lon = lat_lon_e7(10.0, 15.0)
    link.drain()
    link.conn.mav.mission_item_send(
        1, 1, 0, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 2, 0, 0, 0, 0, 0, lat / 1e7, lon / 1e7, 5.0
    )
    assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_ACCEPTED
    _wait_near(link, 10.0, 15.0, 1.0, 40.0)
    assert link.set_mode("BRAKE") == ACCEPTED
    link.conn.mav.mission_item_int_send(
        1, 1, 0, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 2, 0, 0, 0, 0, 0, lat, lon, 5.0
    )
    assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_ERROR
    # DO_REPOSITION outside GUIDED needs the change-mode flag.
    link.conn.mav.command_int_send(
        1,
        1,
        ML.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        ML.MAV_CMD_DO_REPOSITION,
        0,
        0,
        -1,
        0,
        0,
        0,
        lat,
        lon,
        5.0,
    )
    ack = link.wait_message(
        "COMMAND_ACK", 2.0, lambda m: m.command == ML.MAV_CMD_DO_REPOSITION, fresh=False
    )
    assert ack.result == ML.MAV_RESULT_DENIED
    # RTL climbs to RTL_ALT (15 m) above where it is, returns, loiters and lands at home.
    t_rtl = link.sim_time_s
    assert link.command(ML.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
    link.wait_message("HEARTBEAT", 2.0, lambda m: m.custom_mode == RTL)
    link.wait_armed(False, 120.0)
    assert sitl.stop() == 0, sitl.text
    rows = _truth(tmp_path / "truth.csv")
    speeds = [
        math.hypot(float(r["v1_vn_mps"]), float(r["v1_ve_mps"]))
        for r in rows
        if t_slow <= float(r["t_s"]) <= t_there
    ]
    assert 1.8 < max(speeds) < 2.3  # the changed speed, not WPNAV_SPEED's 5 m/s
    after = [r for r in rows if float(r["t_s"]) >= t_rtl]
    climbed_m = -min(float(r["v1_d_m"]) for r in after)
    assert 14.7 < climbed_m < 15.5
    up = next(r for r in after if -float(r["v1_d_m"]) > 14.7)  # climbed first, then returned
    assert math.hypot(float(up["v1_n_m"]) - 10.0, float(up["v1_e_m"]) - 15.0) < 1.5
    last = rows[-1]
    assert (
        math.hypot(float(last["v1_n_m"]), float(last["v1_e_m"])) < 1.5 and last["v1_armed"] == "0"
    )


# --- the mission protocol ---------------------------------------------------------------------


def _wpl(path: Path, items: list[tuple[int, int, tuple[float, ...], float, float, float]]) -> None:
    """A QGC WPL 110 file of (frame, command, params, lat, lon, alt) after home."""
    lines = ["QGC WPL 110", "\t".join(map(str, [0, 1, 0, 16, 0, 0, 0, 0, *HOME, 1]))]
    for seq, (frame, cmd, params, lat, lon, alt) in enumerate(items, start=1):
        lines.append(
            "\t".join(map(str, [seq, 0, frame, cmd, *params, f"{lat:.7f}", f"{lon:.7f}", alt, 1]))
        )
    path.write_text("\n".join(lines) + "\n")


def _upload(link: SimLink, items: list, on_request=None, wait_s: float = 5.0) -> int:
    """MISSION_COUNT, then each requested item as MISSION_ITEM_INT (unless ``on_request``
    says False: leave that request unanswered); returns the final MISSION_ACK."""
    link.drain()
    link.conn.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        msg = link.wait(
            lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
            wait_s,
            "a request or the ACK",
            fresh=False,
        )
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        if on_request is not None and on_request(msg) is False:
            continue
        w = items[msg.seq]
        link.conn.mav.mission_item_int_send(
            1,
            1,
            msg.seq,
            w.frame,
            w.command,
            w.current,
            w.autocontinue,
            w.param1,
            w.param2,
            w.param3,
            w.param4,
            round(w.x * 1e7),
            round(w.y * 1e7),
            w.z,
            0,
        )


def _download(link: SimLink, as_int: bool) -> list:
    link.drain()
    link.conn.mav.mission_request_list_send(1, 1, 0)
    count = link.wait_message("MISSION_COUNT", 5.0, fresh=False).count
    kind = "MISSION_ITEM_INT" if as_int else "MISSION_ITEM"
    out = []
    for seq in range(count):
        send = (
            link.conn.mav.mission_request_int_send if as_int else link.conn.mav.mission_request_send
        )
        send(1, 1, seq, 0)
        out.append(link.wait_message(kind, 5.0, lambda m, s=seq: m.seq == s, fresh=False))
    link.conn.mav.mission_ack_send(1, 1, ML.MAV_MISSION_ACCEPTED, 0)
    return out


def test_a_mission_round_trip_with_mavwp_and_the_protocol_rules(link, tmp_path) -> None:
    plan = tmp_path / "plan.txt"
    lat, lon = (v / 1e7 for v in lat_lon_e7(10.0, 5.0))
    _wpl(
        plan,
        [
            (3, 22, (0, 0, 0, 0), 0.0, 0.0, 8.0),
            (3, 16, (3, 0, 0, 0), lat, lon, 8.0),
            (2, 178, (1, 4.0, -1, 0), 0.0, 0.0, 0.0),
            (3, 21, (0, 0, 0, 0), 0.0, 0.0, 0.0),
        ],
    )
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(plan)) == 5
    items = [loader.wp(i) for i in range(loader.count())]
    assert _upload(link, items) == ML.MAV_MISSION_ACCEPTED
    link.wait_message("STATUSTEXT", 2.0, lambda m: m.text == "Flight plan received", fresh=False)
    for as_int in (True, False):
        back = _download(link, as_int)
        assert len(back) == 5
        assert back[0].command == 16 and abs(back[0].z - HOME[2]) < 0.01  # item 0 is home
        for sent, got in zip(items[1:], back[1:], strict=True):
            # MISSION_ITEM carries degrees as float32: a few millionths of a degree off.
            scale, tol_deg = (1e7, 2e-7) if as_int else (1.0, 4e-6)
            assert (got.frame, got.command) == (sent.frame, sent.command)
            assert (got.param1, got.param2, got.param3, got.z) == (
                sent.param1,
                sent.param2,
                sent.param3,
                sent.z,
            )
            assert abs(got.x / scale - sent.x) < tol_deg and abs(got.y / scale - sent.y) < tol_deg
    saved = tmp_path / "saved.txt"
    reloaded = mavwp.MAVWPLoader()
    for msg in _download(link, True):
        reloaded.add(msg)
    reloaded.save(str(saved))
    assert mavwp.MAVWPLoader().load(str(saved)) == 5

    # An item out of sequence is answered INVALID_SEQUENCE, and the upload goes on.
    sent_wrong = []

    def wrong_first(msg) -> bool:
        if msg.seq == 2 and not sent_wrong:
            sent_wrong.append(msg.seq)
            w = items[3]
            link.conn.mav.mission_item_int_send(
                1, 1, 3, w.frame, w.command, 0, 1, *[0.0] * 4, 0, 0, 0.0, 0
            )
            ack = link.wait_message("MISSION_ACK", 2.0, fresh=False)
            assert ack.type == ML.MAV_MISSION_INVALID_SEQUENCE
        return True

    assert _upload(link, items, wrong_first) == ML.MAV_MISSION_ACCEPTED and sent_wrong
    # An item it cannot fly ends the upload with the matching ACK; the mission stays.
    servo = mavutil.mavlink.MAVLink_mission_item_message(
        1, 1, 1, 2, 183, 0, 1, 1, 1500, 0, 0, 0, 0, 0, 0
    )
    assert _upload(link, [items[0], servo]) == ML.MAV_MISSION_UNSUPPORTED
    nan = mavutil.mavlink.MAVLink_mission_item_message(
        1, 1, 1, 3, 16, 0, 1, math.nan, 0, 0, 0, lat, lon, 8.0, 0
    )
    assert _upload(link, [items[0], nan]) == ML.MAV_MISSION_INVALID_PARAM1
    assert len(_download(link, True)) == 5
    # A ground station that goes silent mid-upload: requests again each second, then 8 s
    # after the last item the upload is cancelled, the mission as it was.
    requests: list[float] = []

    def go_silent(msg) -> bool:
        requests.append(link.sim_time_s)
        return msg.seq < 2

    cancelled = _upload(link, items, go_silent, wait_s=12.0)  # long enough for the timeout
    assert cancelled == ML.MAV_MISSION_OPERATION_CANCELLED
    link.wait_message("STATUSTEXT", 2.0, lambda m: m.text == "Mission upload timeout", fresh=False)
    gaps = [b - a for a, b in zip(requests[2:], requests[3:], strict=False)]
    assert len(requests) >= 8 and all(0.8 < g < 1.4 for g in gaps), requests
    assert len(_download(link, True)) == 5
    # Other mission types, items with no upload open; clear and set current.
    link.conn.mav.mission_count_send(1, 1, 2, ML.MAV_MISSION_TYPE_FENCE)
    assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_UNSUPPORTED
    link.conn.mav.mission_item_int_send(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, 0, 0, 5.0, 0)
    assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_ERROR
    link.conn.mav.mission_set_current_send(1, 1, 3)
    assert link.wait_message("MISSION_CURRENT", 2.0, lambda m: m.seq == 3, fresh=False).total == 4
    assert link.command(ML.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == ACCEPTED
    assert link.wait_message("MISSION_CURRENT", 2.0, lambda m: m.seq == 2, fresh=False)
    assert link.command(ML.MAV_CMD_DO_SET_MISSION_CURRENT, 9) == ML.MAV_RESULT_DENIED
    link.conn.mav.mission_clear_all_send(1, 1, 0)
    assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_ACCEPTED
    assert _download(link, True) == []
    assert link.set_mode("AUTO") == ML.MAV_RESULT_FAILED  # no mission


def test_auto_flies_takeoff_waypoint_hold_and_land_then_rtl(sitl, link, tmp_path) -> None:
    """From the ground (MAV_CMD_MISSION_START): take off, fly a waypoint and hold there its
    param1 seconds, then land where NAV_LAND says. A second mission ends in RTL."""
    lat, lon = lat_lon_e7(12.0, 0.0)
    land_lat, land_lon = lat_lon_e7(12.0, 6.0)
    item = mavutil.mavlink.MAVLink_mission_item_message
    mission = [
        item(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, HOME[0], HOME[1], HOME[2], 0),
        item(1, 1, 1, 3, 22, 0, 1, 0, 0, 0, 0, 0, 0, 6.0, 0),
        item(1, 1, 2, 3, 16, 0, 1, 4, 0, 0, 0, lat / 1e7, lon / 1e7, 6.0, 0),
        item(1, 1, 3, 3, 21, 0, 1, 0, 0, 0, 0, land_lat / 1e7, land_lon / 1e7, 0, 0),
    ]
    assert _upload(link, mission) == ML.MAV_MISSION_ACCEPTED
    assert link.set_mode("GUIDED") == ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert link.command(ML.MAV_CMD_MISSION_START) == ACCEPTED
    link.wait_message("HEARTBEAT", 2.0, lambda m: m.custom_mode == AUTO)
    reached_at = {}
    while len(reached_at) < 3:
        msg = link.wait_message("MISSION_ITEM_REACHED", 60.0, fresh=False)
        reached_at[msg.seq] = link.sim_time_s
    assert sorted(reached_at) == [1, 2, 3]
    link.wait_armed(False, 60.0)
    here = link.wait_message("GLOBAL_POSITION_INT", 2.0)
    assert math.dist(ne_of(here), (12.0, 6.0)) < 1.5 and here.relative_alt < 300
    current = link.wait_message("MISSION_CURRENT", 2.0)
    assert current.mission_state == ML.MISSION_STATE_COMPLETE
    # Without a take-off first, AUTO from the ground is refused, as ArduCopter refuses it.
    no_takeoff = [mission[0], mission[2]]
    assert _upload(link, no_takeoff) == ML.MAV_MISSION_ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_FAILED  # in AUTO
    assert link.set_mode("GUIDED") == ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert link.set_mode("AUTO") == ML.MAV_RESULT_FAILED
    assert link.last["STATUSTEXT"].text == "Auto: Missing Takeoff Cmd"
    # NAV_RETURN_TO_LAUNCH ends the next one: home, and down. AUTO takes off from the ground
    # by itself here (AUTO_OPTIONS bit 1).
    rtl = item(1, 1, 3, 0, 20, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0)
    assert _upload(link, [*mission[:3], rtl]) == ML.MAV_MISSION_ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED  # armed still, or again
    assert link.set_mode("AUTO") == ACCEPTED
    link.wait_message("MISSION_ITEM_REACHED", 60.0, lambda m: m.seq == 2, fresh=False)
    link.wait_armed(False, 120.0)
    assert math.hypot(*ne_of(link.wait_message("GLOBAL_POSITION_INT", 2.0))) < 1.5
    assert link.wait_message("MISSION_CURRENT", 2.0).mission_state == ML.MISSION_STATE_COMPLETE
    # AUTO again after a finished mission starts it again from item 1, as ArduPilot resumes.
    assert link.set_mode("GUIDED") == ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert link.set_mode("AUTO") == ACCEPTED
    link.wait_message("MISSION_ITEM_REACHED", 30.0, lambda m: m.seq == 1, fresh=False)
    assert link.set_mode("LAND") == ACCEPTED
    link.wait_armed(False, 60.0)
    # The hold: the waypoint was done only 4 s (its param1) after the vehicle got there.
    assert sitl.stop() == 0, sitl.text
    rows = _truth(tmp_path / "truth.csv")
    there = next(
        float(r["t_s"])
        for r in rows
        if math.dist((float(r["v1_n_m"]), float(r["v1_e_m"]), float(r["v1_d_m"])), (12, 0, -6)) < 2
    )
    assert 3.8 < reached_at[2] - there < 6.0  # the client reads the clock 0.1 s apart


def test_malformed_commands_and_items_are_refused_and_the_vehicle_flies_on(sitl, link) -> None:
    """NaN, infinities, places off the globe and out-of-range values, in every new handler:
    each is refused with its answer, and the vehicle goes on as if nothing came."""
    mav, nan, inf = link.conn.mav, math.nan, math.inf
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1, nan) == ML.MAV_RESULT_ACCEPTED
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 0, inf) == ML.MAV_RESULT_ACCEPTED
    assert link.command(ML.MAV_CMD_DO_SET_MODE, nan, 4) == ML.MAV_RESULT_DENIED
    assert link.command(ML.MAV_CMD_DO_CHANGE_SPEED, nan, 2) == ML.MAV_RESULT_DENIED
    assert link.command(ML.MAV_CMD_DO_CHANGE_SPEED, 7, 2) == ML.MAV_RESULT_DENIED
    assert link.command(ML.MAV_CMD_DO_SET_MISSION_CURRENT, inf) == ML.MAV_RESULT_DENIED
    _take_off(link, 5.0)
    lat, lon = lat_lon_e7(5.0, 5.0)
    for frame, x, y, z, flags in (
        (ML.MAV_FRAME_GLOBAL_INT, 2**31 - 1, lon, HOME[2] + 5, 1),  # off the globe
        (ML.MAV_FRAME_GLOBAL_INT, 0, 0, HOME[2] + 5, 1),  # the null island
        (ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon, inf, 1),
        (ML.MAV_FRAME_GLOBAL_TERRAIN_ALT, lat, lon, 5.0, 1),
        (ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon, 5.0, nan),  # NaN flags, in GUIDED
    ):
        link.drain()
        mav.command_int_send(1, 1, frame, ML.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, 0, x, y, z)
        ack = link.wait_message(
            "COMMAND_ACK", 2.0, lambda m: m.command == ML.MAV_CMD_DO_REPOSITION, fresh=False
        )
        expected = ACCEPTED if math.isnan(flags) else ML.MAV_RESULT_DENIED
        assert ack.result == expected, (frame, x, y, z, flags)
    for x, y in ((nan, 149.0), (1e20, 149.0)):  # fly-here items with no place in them
        link.drain()
        mav.mission_item_send(
            1, 1, 0, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 2, 0, 0, 0, 0, 0, x, y, 5
        )
        assert link.wait_message("MISSION_ACK", 2.0, fresh=False).type == ML.MAV_MISSION_ERROR
    off = mavutil.mavlink.MAVLink_mission_item_message(
        1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, 95.0, 0, 5, 0
    )
    home = mavutil.mavlink.MAVLink_mission_item_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, *HOME, 0)
    assert _upload(link, [home, off]) == ML.MAV_MISSION_INVALID_PARAM5_X
    mav.set_position_target_global_int_send(
        0, 1, 1, ML.MAV_FRAME_GLOBAL_INT, POSITION_ONLY, 2**31 - 1, lon, HOME[2] + 5, *[0.0] * 8
    )
    mav.timesync_send(-1, 2**63 - 1)
    assert _set_param(link, "MOT_THST_HOVER", 0.0) == pytest.approx(0.45)  # refused, kept
    # Still flying where it was told last (the NaN-flagged reposition, in GUIDED), and
    # answering.
    _wait_near(link, 5.0, 5.0, 1.0, 30.0)
    assert link.command(ML.MAV_CMD_NAV_LAND) == ACCEPTED
    link.wait_armed(False, 60.0)
    assert sitl.stop() == 0, sitl.text
