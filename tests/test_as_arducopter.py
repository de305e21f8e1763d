"""flightsim's SITL refuses what a real ArduCopter 4.7 refuses a companion that assumes too
much: streams it did not ask for, a parameter by its pre-4.7 name, arming before the EKF has
a position."""

from __future__ import annotations

import time

import pytest
from processes import INSTANCE
from processes import sitl as start_sitl
from pymavlink import mavutil

from flightsim.autopilot.ekf3_gps import EKF_SETTLE_S
from flightsim.config.world_config import load_world
from flightsim.sitl.link import tcp_port
from mav_common.firmware import Firmware
from mav_common.signed_link import open_link

ML = mavutil.mavlink
WALL_BACKSTOP_S = 60.0  # a stalled process, not a slow one: every wait counts heartbeats


def _connect(sysid: int = 1) -> mavutil.mavfile:
    """A ground station's MAVLink 2 link to vehicle ``sysid``."""
    return open_link(f"tcp:127.0.0.1:{tcp_port(sysid - 1, INSTANCE)}", 255, 190, "test")


def _read(conn: mavutil.mavfile, heartbeats: int) -> list:
    """Everything the autopilot sends while it sends ``heartbeats`` HEARTBEATs (one a
    second of its clock): a wait on the vehicle's own time, before it streams any clock."""
    got, seen = [], 0
    deadline = time.monotonic() + WALL_BACKSTOP_S
    while seen < heartbeats:
        assert time.monotonic() < deadline, "the SITL stalled"
        msg = conn.recv_match(blocking=True, timeout=5.0)
        assert msg is not None, "the SITL sent nothing for 5 s"
        got.append(msg)
        seen += msg.get_type() == "HEARTBEAT"
    return got


def _command(conn: mavutil.mavfile, command: int, *params: float) -> tuple[int, list]:
    """COMMAND_LONG to vehicle 1: its result, and everything that came in the 3 heartbeats
    after it was sent."""
    conn.mav.command_long_send(1, 1, command, 0, *params, *[0.0] * (7 - len(params)))
    got = _read(conn, 3)
    for msg in got:
        if msg.get_type() == "COMMAND_ACK" and msg.command == command:
            return msg.result, got
    raise AssertionError(f"no COMMAND_ACK for {command} within 3 heartbeats")


def _param(conn: mavutil.mavfile, name: str) -> float | None:
    """PARAM_REQUEST_READ by name: the value, or None when the autopilot knows no such name
    (it answers nothing, as ArduPilot)."""
    conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    for msg in _read(conn, 2):
        if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
            return msg.param_value
    return None


@pytest.fixture
def sitl(tmp_path):
    started = []

    def start(*extra: str):
        child = start_sitl(tmp_path, "--vehicles", "1", *extra)
        started.append(child)
        return _connect()

    yield start
    for child in started:
        child.stop()


def test_nothing_streams_until_the_link_asks(sitl) -> None:
    """Of the streams only HEARTBEAT comes unasked (beside what the autopilot says, and the
    SITL's TIMESYNC requests that pace it); ATTITUDE once SET_MESSAGE_INTERVAL asks for it,
    and a REQUEST_DATA_STREAM group once that asks."""
    conn = sitl()
    unasked = {m.get_type() for m in _read(conn, 3)}
    assert "HEARTBEAT" in unasked and unasked <= {"HEARTBEAT", "STATUSTEXT", "TIMESYNC"}
    result, _ = _command(conn, ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAVLINK_MSG_ID_ATTITUDE, 1e5)
    assert result == ML.MAV_RESULT_ACCEPTED
    kinds = [m.get_type() for m in _read(conn, 2)]
    assert kinds.count("ATTITUDE") >= 10 and "GLOBAL_POSITION_INT" not in kinds
    conn.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_POSITION, 5, 1)
    assert "GLOBAL_POSITION_INT" in {m.get_type() for m in _read(conn, 2)}


@pytest.mark.parametrize(
    ("firmware", "known", "unknown"),
    [("4.7", "MAV_GCS_SYSID", "SYSID_MYGCS"), ("4.6", "SYSID_MYGCS", "MAV_GCS_SYSID")],
)
def test_parameter_names_are_the_releases(sitl, firmware: str, known: str, unknown: str) -> None:
    """4.7 (the default) names the GCS's sysid MAV_GCS_SYSID, 4.6 SYSID_MYGCS, each release
    knowing only its own name; AUTOPILOT_VERSION says which release it is."""
    conn = sitl() if firmware == "4.7" else sitl("--firmware", firmware)
    assert _param(conn, unknown) is None
    assert _param(conn, known) == 255.0
    conn.mav.param_set_send(1, 1, known.encode(), 2.0, ML.MAV_PARAM_TYPE_REAL32)
    assert _param(conn, known) == 2.0
    result, got = _command(conn, ML.MAV_CMD_REQUEST_MESSAGE, ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert result == ML.MAV_RESULT_ACCEPTED
    (version,) = [m for m in got if m.get_type() == "AUTOPILOT_VERSION"]
    assert Firmware.of(version) == Firmware.parse(firmware)


def test_arming_is_refused_until_the_ekf_has_a_position(sitl) -> None:
    """Tried once a second: arming is refused with "Arm: GPS 1: Bad fix", then, with a fix,
    "Arm: Need Position Estimate" until EKF3 says "EKF3 IMU0 origin set" EKF_SETTLE_S later;
    SYS_STATUS's pre-arm bit and EKF_STATUS_REPORT's position say so too."""
    conn = sitl("--wait")  # from power-on: the clock starts with this client
    for msg_id in (ML.MAVLINK_MSG_ID_SYS_STATUS, ML.MAVLINK_MSG_ID_EKF_STATUS_REPORT):
        conn.mav.command_long_send(
            1, 1, ML.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 2.5e5, 0, 0, 0, 0, 0
        )
    assert _command(conn, ML.MAV_CMD_DO_SET_MODE, 1, 4)[0] == ML.MAV_RESULT_ACCEPTED
    refusals, reports = [], []  # the refusals' texts; (kind, ready) with EKF3's texts between
    tries = round(load_world().gps.fix_delay_s + EKF_SETTLE_S) + 5
    for _ in range(tries):
        conn.mav.command_long_send(1, 1, ML.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        result = None
        for msg in _read(conn, 1):
            kind = msg.get_type()
            if kind == "SYS_STATUS":
                prearm = ML.MAV_SYS_STATUS_PREARM_CHECK
                reports.append(("prearm", bool(msg.onboard_control_sensors_health & prearm)))
            elif kind == "EKF_STATUS_REPORT":
                reports.append(("ekf", bool(msg.flags & ML.EKF_POS_HORIZ_ABS)))
            elif kind == "STATUSTEXT" and msg.text.startswith("EKF3"):
                reports.append((msg.text, True))
            elif kind == "STATUSTEXT" and msg.text.startswith("Arm:"):
                refusals.append(msg.text)
            elif kind == "COMMAND_ACK" and msg.command == ML.MAV_CMD_COMPONENT_ARM_DISARM:
                result = msg.result
        if result == ML.MAV_RESULT_ACCEPTED:
            break
    assert result == ML.MAV_RESULT_ACCEPTED, refusals
    assert refusals[0] == "Arm: GPS 1: Bad fix" and refusals[-1] == "Arm: Need Position Estimate"
    assert refusals.count("Arm: Need Position Estimate") >= EKF_SETTLE_S - 1
    origin = reports.index(("EKF3 IMU0 origin set", True))
    assert all(not ready for _, ready in reports[:origin])
    assert [r for r in reports[origin + 2 :] if r[0] == "prearm"][-1] == ("prearm", True)
