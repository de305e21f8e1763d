"""The master's EKF in a flightsim flight, through MAVLink frames as on a live link."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot.ekf3_gps import EKF_SETTLE_S
from flightsim.config.copter_params import load_parm
from flightsim.config.world_config import load_world
from flightsim.mavlink.mavlink_vehicle import MavlinkVehicle
from flightsim.physics.sensors import ImuSample
from flightsim.world import scripted_flights
from flightsim.world.world import World
from mav_common.protocol import Mode, pack_frame
from mav_master.config import load_master
from mav_master.estimation.estimator import DroneEstimator, PaperState, frame_position
from mav_master.lab.sim_bus import SimBus
from mav_master.link.stream_rates import stream_intervals_s

OWN_STREAMS = stream_intervals_s(50.0, "wire")  # what the master asks of its own autopilot


class Flight:
    """Fly the pair through a box, feeding vehicle 1's telemetry to an estimator."""

    def __init__(self, world: World) -> None:
        self.world = world
        link = load_master().link
        self.bus = SimBus(world, (link.sysid, link.compid), OWN_STREAMS)
        self.estimator = DroneEstimator(load_master().estimator, world.vehicles[0].origin)
        self.ekf_err: list[np.ndarray] = []
        self.gps_err: list[np.ndarray] = []
        self.drop_gps = False

    def fly(self, seconds: float) -> None:
        """Feed each message as it is sent, so that truth is compared at the same instant."""
        for _ in range(round(seconds / 0.01)):
            for _, msg in self.bus.receive(0.01):
                self._feed(msg)

    def _feed(self, msg: mavlink.MAVLink_message) -> None:
        if msg.get_srcSystem() == 1:
            if msg.get_type() == "GPS_RAW_INT" and self.drop_gps:
                return
            self.estimator.feed(msg)
            if msg.get_type() == "GPS_RAW_INT" and msg.fix_type >= 3 and self.world.time_s > 10:
                truth = np.array(self.world.states[0].pos_ned_m)
                gps = self.world.vehicles[0].origin.to_ned(
                    msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3
                )
                self.gps_err.append(np.array(gps) - truth)
                self.ekf_err.append(self.estimator.pos_ned_m - truth)

    def error_m(self) -> float:
        return float(
            np.linalg.norm(self.estimator.pos_ned_m - np.array(self.world.states[0].pos_ned_m))
        )


def _rms(errors: list[np.ndarray]) -> float:
    return float(np.sqrt(np.mean([e @ e for e in errors])))


def _airborne(world: World) -> Flight:
    """Airborne at 5 m, the estimator having listened since power-on."""
    f = Flight(world)
    f.fly(world.config.gps.fix_delay_s + EKF_SETTLE_S + 1.0)  # the autopilots' estimates set
    for v in world.vehicles:
        assert v.autopilot.set_mode(Mode.GUIDED) is None
        assert v.autopilot.arm() is None
        assert v.autopilot.takeoff(5.0) is None
    f.fly(8.0)
    return f


@pytest.fixture
def flight(pair: World) -> Flight:
    return _airborne(pair)


def test_ekf_error_is_at_most_half_the_raw_gps_error(flight: Flight) -> None:
    for leg in scripted_flights.BOX:
        for v in flight.world.vehicles:
            v.autopilot.set_velocity_target(leg.vel_ned_mps, leg.yaw_rate_rps)
        for _ in range(int(leg.duration_s / 0.5)):
            for v in flight.world.vehicles:
                v.autopilot.set_velocity_target(leg.vel_ned_mps, leg.yaw_rate_rps)
            flight.fly(0.5)
    ekf, gps = _rms(flight.ekf_err), _rms(flight.gps_err)
    assert len(flight.ekf_err) > 100
    assert ekf <= 0.5 * gps, f"EKF RMS {ekf:.2f} m vs GPS RMS {gps:.2f} m"


def test_a_5s_gps_dropout_coasts_on_the_imu(flight: Flight) -> None:
    flight.fly(3.0)
    before = flight.error_m()
    flight.drop_gps = True
    for _ in range(10):
        for v in flight.world.vehicles:
            v.autopilot.set_velocity_target((1.0, 0.5, 0.0))
        flight.fly(0.5)
    coasted = flight.error_m()
    assert coasted < before + 1.5, f"error grew from {before:.2f} to {coasted:.2f} m in 5 s"
    flight.drop_gps = False
    flight.fly(3.0)
    assert flight.error_m() < 1.0
    assert flight.estimator.gps_rejected == 0 and flight.estimator.resets == 0


def test_after_losing_its_inputs_the_estimator_restarts_from_gps(flight: Flight) -> None:
    """Telemetry that stops for a while (a link outage) does not leave the filter stuck."""
    for v in flight.world.vehicles:
        v.autopilot.set_position_target((6.0, 3.0, -7.0), None)
    flight.bus.receive(8.0)  # the messages of these 8 s are lost
    flight.fly(3.0)
    assert flight.error_m() < 1.0


def test_the_gate_rejects_a_gps_outlier(flight: Flight) -> None:
    flight.fly(2.0)
    est = flight.estimator
    before = est.pos_ned_m
    lat, lon, alt = est.origin.to_geodetic(before[0] + 40.0, before[1], before[2])
    outlier = mavlink.MAVLink_gps_raw_int_message(
        0, 3, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 80, 65535, 0, 0, 12
    )
    est.feed(outlier)
    assert est.gps_rejected == 1
    assert np.linalg.norm(est.pos_ned_m - before) < 0.01


def test_a_flood_of_forged_fixes_between_real_ones_cannot_move_the_estimate(
    flight: Flight, world_config, copter_params
) -> None:
    """Eight fixes 12 m east for every real one, as fast as the real ones come: the gate
    rejects them all, and since each real fix agrees with the IMU-predicted motion, the
    estimate never restarts on the forgery. It stays the estimate of the same flight without
    them (a twin of the same seed)."""
    twin_world = World(world_config, copter_params)
    twin = _airborne(twin_world)
    est = flight.estimator
    forged = 0

    def feed_with_forgeries(msg: mavlink.MAVLink_message) -> None:
        nonlocal forged
        Flight._feed(flight, msg)
        if msg.get_srcSystem() == 1 and msg.get_type() == "GPS_RAW_INT" and msg.fix_type >= 3:
            n, e, d = est.origin.to_ned(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
            lat, lon, alt = est.origin.to_geodetic(n, e + 12.0, d)
            fake = mavlink.MAVLink_gps_raw_int_message(
                msg.time_usec, 3, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                msg.eph, msg.epv, msg.vel, msg.cog, msg.satellites_visible,
            )  # fmt: skip
            for _ in range(8):
                est.feed(fake)
                forged += 1

    flight._feed = feed_with_forgeries  # type: ignore[method-assign]
    worst_m = 0.0
    try:
        for _ in range(20):
            flight.fly(0.5)
            twin.fly(0.5)
            apart = est.pos_ned_m - twin.estimator.pos_ned_m
            worst_m = max(worst_m, float(np.linalg.norm(apart)))
    finally:
        twin_world.close()
    assert forged >= 8 * 40
    assert est.resets == 0 and est.gps_rejected >= forged
    assert worst_m < 1e-6, f"the forgeries moved the estimate {worst_m:.3f} m"


def test_a_real_jump_of_the_gps_restarts_the_estimate_after_two_seconds(flight: Flight) -> None:
    """When every fix disagrees with the estimate for two seconds of IMU time, the estimate
    is what was wrong: it restarts from the GPS."""
    est = flight.estimator
    flight.fly(1.0)
    shift_e_m = 12.0

    def jumped(msg: mavlink.MAVLink_message) -> None:
        if msg.get_srcSystem() == 1 and msg.get_type() == "GPS_RAW_INT" and msg.fix_type >= 3:
            n, e, d = est.origin.to_ned(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
            lat, lon, alt = est.origin.to_geodetic(n, e + shift_e_m, d)
            msg.lat, msg.lon, msg.alt = int(lat * 1e7), int(lon * 1e7), int(alt * 1000)
        if msg.get_srcSystem() == 1:
            est.feed(msg)

    flight._feed = jumped  # type: ignore[method-assign]
    flight.fly(1.5)
    assert est.resets == 0  # 1.5 s of disagreement: still an outlier
    flight.fly(1.5)
    assert est.resets == 1
    truth_e = flight.world.states[0].pos_ned_m[1]
    assert abs(est.pos_ned_m[1] - (truth_e + shift_e_m)) < 1.5


def test_the_paper_state_has_seven_values_per_drone(flight: Flight) -> None:
    flight.fly(1.0)
    goal = np.array([10.0, 0.0, -5.0])
    state = PaperState("home")
    first = state.sample(flight.estimator, goal, 0.0)
    for v in flight.world.vehicles:
        v.autopilot.set_velocity_target((0.0, 0.0, 0.0), math.radians(20.0))
    flight.fly(1.0)
    second = state.sample(flight.estimator, goal, 0.0)
    assert first.shape == (7,) and first.dtype == np.float32
    pos = flight.estimator.pos_ned_m
    assert second[0] == pytest.approx(np.linalg.norm(pos - goal), abs=1e-4)
    assert second[1:4] == pytest.approx([pos[0], pos[1], -pos[2]], abs=1e-4)
    assert first[4:] == pytest.approx([0.0, 0.0, 0.0])  # no previous decision yet
    assert math.degrees(second[6]) == pytest.approx(20.0, abs=5.0)  # the yaw change


@pytest.mark.parametrize(
    ("frame", "heading_deg", "expected"),
    [
        ("home", 90.0, (12.0, 4.0, 5.0)),
        ("goal", 90.0, (2.0, -6.0, 0.0)),
        ("goal-heading", 0.0, (2.0, -6.0, 0.0)),
        ("goal-heading", 90.0, (-6.0, -2.0, 0.0)),  # heading east: north is to the left
        ("goal-heading", 180.0, (-2.0, 6.0, 0.0)),
    ],
)
def test_the_state_frames_put_the_goal_where_they_say(
    frame: str, heading_deg: float, expected: tuple[float, float, float]
) -> None:
    """A drone 2 m north and 6 m west of the goal, seen in each frame and heading."""
    pos, goal = np.array([12.0, 4.0, -5.0]), np.array([10.0, 10.0, -5.0])
    got = frame_position(pos, goal, frame, math.radians(heading_deg))
    assert got == pytest.approx(expected, abs=1e-9)


def test_a_goal_ahead_and_its_mirror_behind_differ_only_in_the_goal_frames() -> None:
    """The reason for the goal frames: from home, the two goals give the same positions."""
    pos = np.array([0.0, -1.0, -5.0])
    ahead, behind = np.array([10.0, 0.0, -5.0]), np.array([-10.0, 0.0, -5.0])
    for frame, alike in (("home", True), ("goal", False), ("goal-heading", False)):
        a, b = (frame_position(pos, g, frame, 0.0) for g in (ahead, behind))
        assert (a == pytest.approx(b)) is alike, frame


def test_an_imu_beyond_the_int16_fields_saturates_instead_of_failing() -> None:
    """A tumbling airframe on the ground can exceed 32 g for a step: the message still goes."""
    world = World(load_world(), load_parm(), seed=0)
    face = MavlinkVehicle(world, 0)
    world.run(0.1)
    world.vehicles[0].imu_sample = ImuSample(world.time_s, (400.0, -400.0, 0.0), (50.0, 0.0, 0.0))
    (msg,) = face.build(mavlink.MAVLINK_MSG_ID_SCALED_IMU)
    (imu,) = mavlink.MAVLink(None).parse_buffer(pack_frame(face.mav, msg))
    assert (imu.xacc, imu.yacc, imu.xgyro) == (32767, -32767, 32767)
