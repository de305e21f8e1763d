"""flightsim sitl driven with pymavlink over real sockets, waiting on simulated time."""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from mav_client import SimLink, take_off_together
from processes import INSTANCE, PORTS, READY_S, still_running
from processes import sitl as start_sitl
from pymavlink import mavutil
from toml_edit import write_toml

from flightsim.config.copter_params import load_parm
from flightsim.config.sim_params import SimParams
from flightsim.config.world_config import DEFAULT_WORLD
from flightsim.sitl.link import MAX_READ_BYTES, UDP_DATAGRAM_BYTES, Link, tcp_port
from flightsim.sitl.link_records import Records
from flightsim.sitl.pacing import LAG_S, REQUEST_EVERY_S
from flightsim.sitl.sitl import POLL_EVERY_S
from mav_common.protocol import VELOCITY_YAW_RATE_MASK
from mav_master.stack.children import Child

ML = mavutil.mavlink
ACCEPTED = ML.MAV_RESULT_ACCEPTED


@pytest.fixture
def sitl(tmp_path):
    proc = start_sitl(tmp_path)
    yield proc
    proc.stop()


@pytest.fixture
def links(sitl):
    pair = [SimLink(1), SimLink(2)]
    yield pair
    for link in pair:
        link.close()


@pytest.fixture
def link1(sitl):
    link = SimLink(1)
    yield link
    link.close()


@pytest.fixture
def link2(sitl):
    link = SimLink(2)
    yield link
    link.close()


def _truth(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_banner_says_where_to_connect(sitl) -> None:
    text = sitl.text
    for i in (0, 1):
        assert f"{PORTS.autopilot(i)} (also sending to udp:127.0.0.1:{PORTS.gcs_udp(i)})" in text


def test_an_instance_moves_every_port_by_ten(tmp_path) -> None:
    """--instance N serves vehicle i on TCP 5760+10(N+i) and UDP 14550+10(N+i), as ArduPilot's
    -I: a second SITL on another instance runs beside the first."""
    first = start_sitl(tmp_path / "first")
    try:
        other = INSTANCE + 200  # far from every worker's own (2K)
        second = Child.start(
            "flightsim sitl", "flightsim.cli", ["sitl", "--speedup", "20", "--instance", str(other)]
        )
        second.wait_for("running at", READY_S)
        assert f"tcp:127.0.0.1:{tcp_port(1, other)}" in second.text
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp_port(1, other)}")
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10).get_srcSystem() == 2
        conn.close()
        assert second.stop() == 0, second.text
    finally:
        first.stop()


def test_heartbeat_is_an_arducopter_on_the_ground(sitl) -> None:
    """pymavlink sees a Copter: its mode mapping, mode names and arming helpers work."""
    link1 = SimLink(1, pace=False)  # read through pymavlink's own helpers too
    conn = link1.conn
    hb = conn.wait_heartbeat(timeout=5)
    assert hb.type == ML.MAV_TYPE_QUADROTOR and hb.autopilot == ML.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert conn.mode_mapping()["GUIDED"] == 4
    assert conn.flightmode == "STABILIZE"
    assert not conn.motors_armed()
    link1.wait_ready_to_arm()
    conn.set_mode("GUIDED")
    link1.wait_message("HEARTBEAT", 5, lambda m: m.custom_mode == 4)
    conn.arducopter_arm()
    conn.motors_armed_wait()
    assert conn.motors_armed()


def test_both_take_off_with_the_object_fly_guided_velocity_and_land(sitl, links, tmp_path) -> None:
    """Take-off of both with the object, GUIDED velocity flight of the pair, LAND, disarm."""
    take_off_together(links, 5.0)
    for link in links:
        link.wait_altitude(4.7, 5.3, 20.0)
    start_n = [link.last["LOCAL_POSITION_NED"].x for link in links]
    for _ in range(16):  # 4 s (sim) of 2 m/s north, re-sent at 4 Hz
        for link in links:
            link.send_velocity(2.0, 0.0, 0.0)
        links[0].wait_message("LOCAL_POSITION_NED", 1.0)
        t0 = links[0].sim_time_s
        while links[0].sim_time_s < t0 + 0.25:
            links[0].recv()
    for link in links:
        link.wait_groundspeed(1.7, 2.3, 2.0)
    for link in links:
        assert link.command(ML.MAV_CMD_NAV_LAND) == ACCEPTED
    for link in links:
        link.wait_armed(False, 60.0)
    for i, link in enumerate(links):
        moved = link.last["LOCAL_POSITION_NED"].x - start_n[i]
        assert moved > 5.0, f"vehicle {i + 1} moved {moved:.1f} m north"
    code, out = sitl.stop(), sitl.text
    assert code == 0
    rows = _truth(tmp_path / "truth.csv")
    carried = [r for r in rows if -float(r["payload_d_m"]) > 2.0]
    assert carried and all(r["payload_state"] == "attached" for r in carried), out


def test_guid_timeout_stops_the_vehicle_on_sim_time(link1) -> None:
    """Velocity targets that stop arriving are replaced by a stop after GUID_TIMEOUT."""
    link = link1
    link.take_off(5.0)
    link.wait_altitude(4.7, 5.3, 20.0)
    for _ in range(12):
        link.send_velocity(0.0, 2.0, 0.0)
        link.wait_message("ATTITUDE", 1.0)
        t0 = link.sim_time_s
        while link.sim_time_s < t0 + 0.25:
            link.recv()
    link.wait_groundspeed(1.7, 2.3, 1.0)
    last_sent = link.sim_time_s
    timeout_s = load_parm().GUID_TIMEOUT
    # Still moving just before the timeout ...
    msg = link.wait_message("GLOBAL_POSITION_INT", 5.0, lambda m: link.sim_time_s > last_sent + 2)
    assert math.hypot(msg.vx, msg.vy) / 100 > 1.5
    # ... stopped a few seconds after it.
    link.wait_groundspeed(0.0, 0.2, timeout_s + 5.0)
    assert link.sim_time_s > last_sent + timeout_s


def test_parameter_round_trip(sitl) -> None:
    """PARAM_REQUEST_LIST, PARAM_REQUEST_READ by name and index, PARAM_SET -> PARAM_VALUE;
    the autopilot's parameters, then the SIM_ ones, as ArduPilot SITL lists both."""
    links = [SimLink(1), SimLink(2)]
    link = links[1]
    names = load_parm().names() + SimParams.names()
    link.drain()  # at the present, so that the reply's timeout runs from now
    link.conn.mav.param_request_list_send(2, 1)
    seen: dict[str, float] = {}
    while len(seen) < len(names):
        msg = link.wait_message("PARAM_VALUE", 5.0, fresh=False)
        assert msg.param_count == len(names)
        assert msg.param_index == names.index(msg.param_id)
        seen[msg.param_id] = msg.param_value
    assert seen["GUID_TIMEOUT"] == 3.0 and seen["SIM_GPS1_ENABLE"] == 1.0
    link.drain()
    link.conn.mav.param_set_send(2, 1, b"WPNAV_SPEED", 700.0, ML.MAV_PARAM_TYPE_REAL32)
    msg = link.wait_message("PARAM_VALUE", 5.0, lambda m: m.param_id == "WPNAV_SPEED", fresh=False)
    assert msg.param_value == 700.0
    link.drain()
    link.conn.mav.param_request_read_send(2, 1, b"WPNAV_SPEED", -1)
    assert link.wait_message("PARAM_VALUE", 5.0, fresh=False).param_value == 700.0
    index = names.index("ANGLE_MAX")
    link.drain()
    link.conn.mav.param_request_read_send(2, 1, b"", index)
    msg = link.wait_message("PARAM_VALUE", 5.0, fresh=False)
    assert (msg.param_id, msg.param_index) == ("ANGLE_MAX", index)
    # The other vehicle keeps its own value.
    links[0].drain()
    links[0].conn.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
    assert links[0].wait_message("PARAM_VALUE", 5.0, fresh=False).param_value == 500.0


def test_command_acks(tmp_path) -> None:
    """Each command gets the COMMAND_ACK result ArduCopter would give."""
    # A GPS fix a minute after power-on: the arming before it is asked while this test's
    # client keeps the world's pace, however late a busy machine lets it connect.
    world = tmp_path / "world.toml"
    write_toml(world, {"gps": {"fix_delay_s": 60.0}}, DEFAULT_WORLD)
    sim = start_sitl(tmp_path, "--world", str(world))
    link = SimLink(1)
    try:
        _command_acks(link)
    finally:
        link.close()
        sim.stop()


def _command_acks(link: SimLink) -> None:
    # Arming before the GPS fix fails, with ArduCopter's STATUSTEXT.
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_FAILED
    assert link.last["STATUSTEXT"].text == "Arm: GPS 1: Bad fix"  # sent just before the ACK
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 7) == ML.MAV_RESULT_DENIED
    assert link.command(ML.MAV_CMD_DO_SET_MODE, 1, 99) == ML.MAV_RESULT_DENIED
    assert link.command(ML.MAV_CMD_DO_FENCE_ENABLE, 1) == ML.MAV_RESULT_UNSUPPORTED
    assert link.command(ML.MAV_CMD_REQUEST_MESSAGE, ML.MAVLINK_MSG_ID_HOME_POSITION) == (
        ML.MAV_RESULT_TEMPORARILY_REJECTED
    )
    link.wait_ready_to_arm(75.0)
    assert link.command(ML.MAV_CMD_REQUEST_MESSAGE, ML.MAVLINK_MSG_ID_HOME_POSITION) == ACCEPTED
    assert link.wait_message("HOME_POSITION", 2.0, fresh=False).latitude != 0
    # Take-off outside GUIDED fails; calibration while armed is temporarily rejected.
    assert link.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert link.command(ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == ML.MAV_RESULT_FAILED
    assert link.command(ML.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 1) == (
        ML.MAV_RESULT_TEMPORARILY_REJECTED
    )
    # SET_MESSAGE_INTERVAL changes a stream's rate.
    assert link.command(ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAVLINK_MSG_ID_SIMSTATE, 1e6) == (
        ACCEPTED
    )
    stamps = []
    while len(stamps) < 3:
        link.wait_message("SIMSTATE", 5.0, fresh=False)
        stamps.append(link.sim_time_s)
    assert 0.8 <= stamps[2] - stamps[1] <= 1.2


def _frame(mav, msg) -> bytes:
    return msg.pack(mav)


def test_bad_input_is_dropped_and_the_vehicle_keeps_flying(sitl, link1) -> None:
    """Garbage, bad CRCs, unknown ids, other sysids and absurd setpoints change nothing."""
    link, other = link1, SimLink(2)
    link.take_off(5.0)
    link.wait_altitude(4.7, 5.3, 20.0)
    sender = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    bad_crc = bytearray(sender.heartbeat_encode(6, 8, 0, 0, 0).pack(sender))
    bad_crc[-1] ^= 0xFF
    unknown_id = bytes([0xFD, 2, 0, 0, 0, 255, 190]) + struct.pack("<I", 60000)[:3] + b"\0\0xx"
    nan = float("nan")
    junk = [
        bytes(bad_crc),
        unknown_id,
        # A velocity for another sysid, and one for another component.
        sender.set_position_target_local_ned_encode(
            0, 7, 1, 1, VELOCITY_YAW_RATE_MASK, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0
        ).pack(sender),
        sender.set_position_target_local_ned_encode(
            0, 1, 99, 1, VELOCITY_YAW_RATE_MASK, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0
        ).pack(sender),
        # NaN, infinite and absurd setpoints.
        sender.set_position_target_local_ned_encode(
            0, 1, 1, 1, VELOCITY_YAW_RATE_MASK, 0, 0, 0, nan, 0, 0, 0, 0, 0, 0, 0
        ).pack(sender),
        sender.set_position_target_local_ned_encode(
            0, 1, 1, 1, 0x9F8, math.inf, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0
        ).pack(sender),
        sender.set_position_target_local_ned_encode(
            0, 1, 1, 1, VELOCITY_YAW_RATE_MASK, 0, 0, 0, 900, 0, 0, 0, 0, 0, 0, 0
        ).pack(sender),
        # Garbage last: a stray start byte swallows up to a frame's length of what follows, as
        # on any MAVLink link; the zeros after it carry the parser past that.
        b"\x00\xfe\xfd garbage \xfd\xfd\xff" * 20 + bytes(300),
    ]
    for blob in junk:
        link.conn.write(blob)
    # A setpoint in the wrong mode is refused too.
    assert link.set_mode("LOITER") == ACCEPTED
    link.send_velocity(3.0, 0.0, 0.0)
    here = link.wait_message("LOCAL_POSITION_NED", 2.0)
    t0 = link.sim_time_s
    while link.sim_time_s < t0 + 5.0:
        link.recv()
    there = link.last["LOCAL_POSITION_NED"]
    assert math.hypot(there.x - here.x, there.y - here.y) < 0.5
    link.wait_altitude(4.7, 5.3, 1.0)
    # Still answering, and the other vehicle's client never lost sync.
    assert link.set_mode("GUIDED") == ACCEPTED
    other.wait_message("HEARTBEAT", 3.0)
    assert other.conn.mav.total_receive_errors == 0
    code, out = sitl.stop(), sitl.text
    assert code == 0
    summary = next(line for line in out.splitlines() if line.startswith("vehicle 1: dropped"))
    for reason in (
        "bad frame",
        "unknown message id",
        "other sysid",
        "other compid",
        "non-finite setpoint",
        "absurd setpoint",
    ):
        assert reason in summary, summary
    assert "Targets need GUIDED mode" in summary


def test_a_flooding_client_gets_one_short_read_a_turn(tmp_path) -> None:
    """The read budget that keeps a flood from starving the physics, on the link process's
    own sockets: each ready client gets one read of at most MAX_READ_BYTES a turn, however
    much it sent, while a quiet client beside it gets its turn too (and the physics serves
    one such read a poll when it runs behind: sitl.py)."""
    ours, theirs = socket.socketpair()
    link = Link(ours, 1, INSTANCE, None, 0)
    clients = [socket.create_connection(("127.0.0.1", tcp_port(0, INSTANCE))) for _ in range(2)]
    try:
        while len(link.endpoints[0].clients) < 2:
            link._serve_clients(READY_S)  # the accepts
        flood, quiet = clients
        flood.sendall(b"\xfd\x09\x00\x00\x00garbage" * 4000)  # 48 kB
        gcs = ML.MAVLink(None, 255, 190)
        quiet.sendall(gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs))
        heard = []
        while len(heard) < 2:
            link._serve_clients(READY_S)
            heard += [r for r in Records().feed(bytes(link._untaken)) if r[0] == "heard"]
            link._untaken.clear()
        assert {r[2] for r in heard} == {0, 1}  # one turn each
        assert all(sum(len(data) for data, _ in r[3]) <= MAX_READ_BYTES for r in heard)
    finally:
        for client in clients:
            client.close()
        link.close()
        theirs.close()


def test_clients_come_and_go(sitl) -> None:
    """Several clients at once; one leaving and coming back does not disturb the others."""
    a, b = SimLink(1), SimLink(1)
    a.wait_message("HEARTBEAT", 3.0)
    b.wait_message("HEARTBEAT", 3.0)
    a.close()
    b.wait_message("HEARTBEAT", 3.0)
    again = SimLink(1)
    again.wait_message("HEARTBEAT", 3.0)
    assert b.conn.mav.total_receive_errors == 0
    again.close()
    b.close()


def _link_pid(sitl: Child) -> int:
    """The SITL's one child: its link process."""
    pid = sitl.proc.pid
    (child,) = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return int(child)


def test_a_second_sitl_on_the_same_ports_says_so_in_a_sentence(sitl, tmp_path) -> None:
    args = ["sitl", "--speedup", "20", "--instance", str(INSTANCE)]
    second = Child.start("flightsim sitl", "flightsim.cli", args)
    assert second.wait(READY_S) != 0
    assert f"cannot listen on TCP 127.0.0.1:{tcp_port(0, INSTANCE)}" in second.text
    assert "is another SITL running?" in second.text and "Traceback" not in second.text


def test_a_killed_link_process_stops_the_sitl_with_a_sentence(sitl) -> None:
    os.kill(_link_pid(sitl), signal.SIGKILL)
    assert sitl.wait(READY_S) != 0
    assert "the SITL's link process (its sockets and tlogs) ended" in sitl.text
    assert "Traceback" not in sitl.text


def test_a_killed_sitl_takes_its_link_process_and_ports_with_it(tmp_path) -> None:
    first = start_sitl(tmp_path / "first")
    link_pid = _link_pid(first)
    first.proc.kill()
    first.wait(READY_S)
    assert still_running([link_pid]) == []
    again = start_sitl(tmp_path / "again")  # on the same ports, free again
    assert again.stop() == 0, again.text


def test_a_ground_station_on_udp_gets_whole_frames_and_every_stream(sitl) -> None:
    """Vehicle 2's UDP telemetry, read by a raw socket: each datagram holds whole frames (a
    poll's frames share datagrams, as ArduPilot's do), none larger than UDP_DATAGRAM_BYTES,
    and the streams a client asked for all arrive. The UDP port is a channel of its own, as
    each of ArduPilot's is: its sequence numbers run on without a gap while a TCP client is
    answered (each answer numbered on the TCP channel alone)."""
    asking = SimLink(2, pace=False)  # over TCP: the UDP side only listens
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", PORTS.gcs_udp(1)))
    sock.settimeout(5.0)
    parser = ML.MAVLink(None)
    frames_per_datagram, kinds, seqs = [], set(), []
    try:
        while len(frames_per_datagram) < 300:
            datagram = sock.recv(65535)
            assert len(datagram) <= UDP_DATAGRAM_BYTES
            messages = parser.parse_buffer(datagram) or []
            assert parser.buf_len() == 0  # nothing left over: whole frames only
            asking.conn.mav.param_request_read_send(2, 1, b"SYSID_THISMAV", -1)  # answered on TCP
            frames_per_datagram.append(len(messages))
            for msg in messages:
                assert msg.get_srcSystem() == 2
                kinds.add(msg.get_type())
                seqs.append(msg.get_seq())
    finally:
        sock.close()
        asking.close()
    assert parser.total_receive_errors == 0 and min(frames_per_datagram) >= 1
    assert max(frames_per_datagram) > 1
    assert {"HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= kinds
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False))


def test_a_sitl_behind_the_wall_clock_still_sends_every_frame_whole_and_in_order(
    tmp_path,
) -> None:
    """At a speed-up no machine keeps, the streams are handed to the link every few polls:
    vehicle 2's datagrams then carry several polls' frames, whole, in sequence, and with
    nothing missing between them (its ATTITUDE, asked for at every 10 ms poll, comes for
    each poll). Between datagrams only order is checked: a receiver on a machine this busy
    may lose whole datagrams from its socket's buffer, which is UDP's, not the SITL's."""
    proc = start_sitl(tmp_path, speedup=1000.0)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        link = SimLink(2)
        link.wait_message("TIMESYNC", 5.0, lambda m: m.tc1 == 0)  # answered as read
        # Until the SITL has read that answer, the world runs free: 5 s of its time is a few
        # milliseconds of a busy machine's, and a command's answer would be late by its clock.
        assert "the world keeps pace with it" in proc.wait_for("vehicle 2: client", READY_S)
        assert link.command(ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAVLINK_MSG_ID_ATTITUDE, 1e4) == (
            ACCEPTED
        )
        link.close()
        sock.bind(("127.0.0.1", PORTS.gcs_udp(1)))
        sock.settimeout(5.0)
        parser = ML.MAVLink(None)
        datagrams = []  # per datagram: its sequence numbers, and its ATTITUDEs' stamps (ms)
        while sum(len(stamps) for _, stamps in datagrams) < 500:
            datagram = sock.recv(65535)
            assert len(datagram) <= UDP_DATAGRAM_BYTES
            messages = parser.parse_buffer(datagram) or []
            assert parser.buf_len() == 0
            seqs = [msg.get_seq() for msg in messages]
            stamps = [m.time_boot_ms for m in messages if m.get_type() == "ATTITUDE"]
            datagrams.append((seqs, stamps))
    finally:
        sock.close()
        proc.stop()
    assert parser.total_receive_errors == 0
    for seqs, _ in datagrams:
        assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False)), seqs
    # The first datagrams may hold ATTITUDEs made at the rate asked before (SimLink's default),
    # as many as a busy link process had queued when this test bound its socket. From the first
    # two ATTITUDEs a poll apart, the new rate is in effect, and each poll has its own.
    in_effect, polls_checked = False, 0
    for _, stamps in datagrams:
        for a, b in zip(stamps, stamps[1:], strict=False):
            if in_effect:
                assert 9 <= b - a <= 11, stamps
                polls_checked += 1
            in_effect = in_effect or 9 <= b - a <= 11
    assert polls_checked >= 100
    firsts = [stamps[0] for _, stamps in datagrams if stamps]
    assert firsts == sorted(firsts)
    assert max(len(stamps) for _, stamps in datagrams) >= 3


def test_sigterm_stops_cleanly_and_the_tlog_opens_in_mavlogdump(sitl, link1, tmp_path) -> None:
    """SIGTERM flushes the logs; mavlogdump.py reads the tlog, with messages in and out."""
    link1.wait_gps_fix()
    assert link1.set_mode("GUIDED") == ACCEPTED
    link1.wait_message("HEARTBEAT", 3.0, lambda m: m.custom_mode == 4)
    code, out = sitl.stop(signal.SIGTERM), sitl.text
    assert code == 0 and "Traceback" not in out
    assert "logs flushed" in out
    tlog = tmp_path / "tlogs" / "vehicle1.tlog"
    dump = subprocess.run(
        [
            sys.executable,
            "-m",
            "pymavlink.tools.mavlogdump",
            "--types",
            "HEARTBEAT,COMMAND_LONG",
            str(tlog),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert dump.returncode == 0, dump.stderr
    lines = dump.stdout.splitlines()
    assert any("HEARTBEAT" in line and "custom_mode : 4" in line for line in lines)
    assert any("COMMAND_LONG" in line for line in lines)  # what the client sent
    assert len(_truth(tmp_path / "truth.csv")) > 10


def test_position_targets_in_local_and_body_offset_frames(link2) -> None:
    """Position targets are honoured in LOCAL_NED and BODY_OFFSET_NED."""
    link = link2
    link.take_off(5.0)
    link.wait_altitude(4.7, 5.3, 20.0)
    start = link.wait_message("LOCAL_POSITION_NED", 1.0)
    mask = 0b0000_1001_1111_1000  # position only
    link.conn.mav.set_position_target_local_ned_send(
        0, 2, 1, ML.MAV_FRAME_BODY_OFFSET_NED, mask, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    link.wait_message(
        "LOCAL_POSITION_NED", 15.0, lambda m: abs(m.x - start.x - 3) < 0.2 and abs(m.vx) < 0.1
    )
    link.conn.mav.set_position_target_local_ned_send(
        0, 2, 1, ML.MAV_FRAME_LOCAL_NED, mask, 0, 1, -7, 0, 0, 0, 0, 0, 0, 0, 0
    )
    link.wait_message(
        "LOCAL_POSITION_NED",
        20.0,
        lambda m: math.dist((m.x, m.y, m.z), (0, 1, -7)) < 0.3 and abs(m.vz) < 0.1,
    )


def test_the_world_keeps_the_pace_of_a_client_that_answers_timesync(sitl) -> None:
    """On the vehicles' own reports (the logic on a synthetic clock: test_pacing.py): a client
    that does not answer the vehicle's TIMESYNC requests is not waited for; one that answers
    and then stops holds the world within LAG_S of its last answer, until the SITL lets it go
    (after STALL_WALL_S of wall time), says so and when, and runs on."""
    free = SimLink(2, pace=False)
    start_s = free.wait_message("ATTITUDE", 5.0).time_boot_ms / 1000.0
    free.wait_message("ATTITUDE", 10.0, lambda m: m.time_boot_ms / 1000.0 > start_s + 5.0)
    paced = SimLink(1)
    paced.wait_message("TIMESYNC", 5.0, lambda m: m.tc1 == 0)  # answered as read
    # The world waits for a client only from the SITL's reading of its first answer: until
    # then it runs on, however old the request answered.
    assert "the world keeps pace with it" in sitl.wait_for("vehicle 1: client", READY_S)
    answered = paced.wait_message("TIMESYNC", 5.0, lambda m: m.tc1 == 0)  # sent since
    paced.pace = False  # from here on it answers nothing
    line = sitl.wait_for("vehicle 1: client", READY_S)
    assert "stopped answering TIMESYNC" in line, sitl.text
    let_go_s = float(re.search(r"at t = ([0-9.]+) s", line).group(1))
    # Held LAG_S past its last answer (this request's, or the next one's if it was already
    # on its way), and let go at a poll after.
    assert LAG_S < let_go_s - answered.ts1 / 1e9 <= LAG_S + REQUEST_EVERY_S + 2 * POLL_EVERY_S

    free.wait_message("ATTITUDE", 10.0, lambda m: m.time_boot_ms / 1000.0 > let_go_s + 2.0)
