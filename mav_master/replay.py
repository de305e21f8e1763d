"""``mav-master replay``: the master's estimator run over recorded tlogs.

Every vehicle in the logs (any sysid whose autopilot sends GPS_RAW_INT) gets its own EKF. The
paper's 7-D state is sampled once per action period of the vehicle's own clock into
``states.csv``, with x, y, z in master.toml's state frame (home is the midpoint of the
vehicles' homes; ``goal-heading`` turns each row to that vehicle's own heading, the pair's
observation to the pair's), and the estimated tracks are drawn into ``trajectory.png``; the
master's estimates of each drone's share of the object go into ``loads.csv``.
With a policy and two vehicles, each recorded decision of the first vehicle (its setpoints
after the master's mission record, said as the pair sets off: those before are the
take-off's) is compared with the action the policy picks from the same estimate. A master's
own logs are estimated from where its estimators started, once its streams were
acknowledged, so that the estimate is the one it decided on.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.errors import UserError
from mav_common.firmware import RENAMED_IN_4_7
from mav_common.gcs_failsafe import gcs_failsafe_params
from mav_common.geo import GeoOrigin
from mav_common.plot import Track, plot_tracks
from mav_common.protocol import AUTOPILOT_COMPID, GPS_FIX_3D, home_of
from mav_master.config import MasterConfig
from mav_master.estimation.estimator import DroneEstimator, PairObservation, PaperState
from mav_master.mission.mission_record import LOAD_NAMES, is_record_text, read_record
from mav_master.policy.actions import Action, PeriodGrid
from mav_master.policy.policies import Policy, Situation
from mav_master.tlog_reader import read_tlog

STATE_COLUMNS = ["t_s", "sysid", "d_m", "x_m", "y_m", "z_m", "droll_rad", "dpitch_rad", "dyaw_rad"]
LOAD_COLUMNS = ["t_s", "drone", "share_n"]  # the master's load1_n and load2_n, as it said them
WANTED = (
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    mavlink.MAVLINK_MSG_ID_COMMAND_ACK,  # only to find where a master's estimators began
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,  # the master's record of its mission
    mavlink.MAVLINK_MSG_ID_STATUSTEXT,
)
NOT_ESTIMATED = ("COMMAND_ACK", "NAMED_VALUE_FLOAT", "STATUSTEXT")  # read for the above only
# One IMU stream feeds the estimator; the first of these a log holds.
IMU_PREFERENCE = (
    mavlink.MAVLINK_MSG_ID_SCALED_IMU,
    mavlink.MAVLINK_MSG_ID_RAW_IMU,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU2,
)


@dataclass
class ReplayResult:
    frames: int
    bad_frames: int
    truncated: bool
    vehicles: list[int]
    rows: int
    agreement: float | None = None
    compared: int = 0
    per_vehicle_gps: dict[int, tuple[int, int]] = field(default_factory=dict)
    tracks: list[Track] = field(default_factory=list)
    goal_ne_m: tuple[float, float] = (0.0, 0.0)
    goal_recorded: bool = False  # read from the master's own record in the logs
    decisions: list[np.ndarray] = field(default_factory=list)  # each compared one's 14-D input
    shares: int = 0  # the master's estimates of the drones' shares of the object, in loads.csv

    def plot(self, out_png: Path) -> None:
        plot_tracks(self.tracks, out_png, self.goal_ne_m)


def recorded_action(
    msg: mavlink.MAVLink_message, heading_rad: float, forward_mps: float
) -> Action | None:
    """The action a recorded setpoint of the left (master's) drone stands for; None if it
    holds (its velocity then only the pair's shape's correction, under half ``forward_mps``:
    mission/formation.py)."""
    if abs(msg.yaw_rate) > 1e-3:
        return Action.RIGHT if msg.yaw_rate > 0 else Action.LEFT
    along = msg.vx * math.cos(heading_rad) + msg.vy * math.sin(heading_rad)
    return Action.FORWARD if along > forward_mps / 2.0 else None


def replay(
    logs: list[Path],
    config: MasterConfig,
    out_dir: Path,
    goal_ned_m: tuple[float, float, float] | None = None,
    policy: Policy | None = None,
) -> ReplayResult:
    """Run an estimator per vehicle over ``logs``; with ``policy``, re-derive the recorded
    decisions of the first two vehicles from the same 14-D observation a live mission builds
    (the goal is ``goal_ned_m``, else the one the master recorded in its logs; without either,
    the states are measured from home, and a policy is refused)."""
    read = _read(logs)
    origin, vehicles = _origin(read.messages, logs)
    master = (config.link.sysid, config.link.compid)
    said = read_record(
        [m for _, m in read.messages if (m.get_srcSystem(), m.get_srcComponent()) == master]
    )
    if said.frame is not None and said.frame != config.state.frame:
        raise UserError(
            f"the master of these logs built its state in the {said.frame!r} frame, and "
            f"master.toml's [state] frame is {config.state.frame!r}"
        )
    goal_recorded = goal_ned_m is None and said.goal_ned_m is not None
    goal_ned_m = said.goal_ned_m if goal_ned_m is None else goal_ned_m
    if policy is not None and goal_ned_m is None:
        raise UserError(
            "these logs record no goal (no master's mission record in them): "
            "give the mission's --goal N,E to compare a policy's decisions"
        )
    goal = np.array(goal_ned_m if goal_ned_m is not None else (0.0, 0.0, 0.0))
    run = _Replay(config, origin, vehicles, read.imu_type, goal, policy)
    for _, msg in read.messages[_estimators_start(read.messages) :]:
        run.feed(msg)
    _write_csv(out_dir / "states.csv", STATE_COLUMNS, run.rows)
    if run.shares:
        _write_csv(out_dir / "loads.csv", LOAD_COLUMNS, run.shares)
    return ReplayResult(
        read.frames,
        read.bad_frames,
        read.truncated,
        vehicles,
        len(run.rows),
        run.matches / run.compared if run.compared else None,
        run.compared,
        {s: (e.gps_accepted, e.gps_rejected) for s, e in run.estimators.items()},
        [run.tracks[s] for s in vehicles],
        (float(goal[0]), float(goal[1])),
        goal_recorded,
        run.decisions,
        len(run.shares),
    )


@dataclass
class _Logs:
    """What the logs hold, merged in time order: the messages replay reads, and the counts."""

    messages: list[tuple[float, mavlink.MAVLink_message]]
    imu_type: str | None  # the IMU stream the estimators are fed
    frames: int
    bad_frames: int
    truncated: bool


def _read(logs: list[Path]) -> _Logs:
    contents = [read_tlog(log) for log in logs]
    present = set().union(*(c.message_ids() for c in contents))
    imu = [msg_id for msg_id in IMU_PREFERENCE if msg_id in present][:1]
    messages = [m for c in contents for m in c.decode((*WANTED, *imu))]
    messages.sort(key=lambda tm: tm[0])
    return _Logs(
        messages,
        mavlink.mavlink_map[imu[0]].msgname if imu else None,
        sum(c.frames for c in contents),
        sum(c.bad_frames for c in contents),
        any(c.truncated for c in contents),
    )


class _Replay:
    """The estimators over the logs' messages, in order: each vehicle's states and track, the
    master's shares of the object, and (with a policy) each recorded decision against the
    policy's."""

    def __init__(
        self,
        config: MasterConfig,
        origin: GeoOrigin,
        vehicles: list[int],
        imu_type: str | None,
        goal: np.ndarray,
        policy: Policy | None,
    ) -> None:
        self.config = config
        self.goal = goal
        self.policy = policy
        self.master = (config.link.sysid, config.link.compid)
        self.estimators = {s: DroneEstimator(config.estimator, origin, imu_type) for s in vehicles}
        self.observation = PairObservation(config.state.frame)
        self.states = {s: PaperState(config.state.frame) for s in vehicles}
        self.next_sample = {s: -math.inf for s in vehicles}
        self.tracks: dict[int, Track] = {s: Track(f"vehicle {s}", [], [], [], []) for s in vehicles}
        self.rows: list[list[float]] = []
        self.matches = self.compared = 0
        self.decisions: list[np.ndarray] = []
        self.pair = vehicles[:2] if policy is not None and len(vehicles) >= 2 else None
        self.periods = PeriodGrid(config.actions.period_s)  # the mission's own grid
        self.set_off = False  # the master has said its mission record: its setpoints decide
        self.shares: list[list[float]] = []  # the master's estimates of each drone's share

    def feed(self, msg: mavlink.MAVLink_message) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) == self.master:
            self._master_said(msg)
        if self.pair and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(msg)
        elif msg.get_srcComponent() == AUTOPILOT_COMPID and msg.get_type() not in NOT_ESTIMATED:
            self._estimate(msg)

    def _master_said(self, msg: mavlink.MAVLink_message) -> None:
        self.set_off = self.set_off or is_record_text(msg)
        if msg.get_type() == "NAMED_VALUE_FLOAT" and msg.name in LOAD_NAMES:
            share = [msg.time_boot_ms / 1000.0, LOAD_NAMES.index(msg.name) + 1, msg.value]
            self.shares.append(share)

    def _setpoint(self, msg: mavlink.MAVLink_message) -> None:
        """Decisions come once a period, on the mission's grid; the setpoints between them are
        re-sends, each sent before the period ends (however late a loaded master sends it),
        and the next decision at its end or after, both stamped with the autopilot's exact ms."""
        decided_s, pair = msg.time_boot_ms / 1000.0, self.pair
        if not self.set_off or msg.target_system != pair[0]:
            return
        if decided_s < self.periods.end_s - 0.0005:
            return
        pair_estimators = [self.estimators[s] for s in pair]
        if not all(e.initialised for e in pair_estimators):
            return
        self.periods.begin(decided_s)
        situation = Situation.of(pair_estimators, self.goal, self.config)
        recorded = recorded_action(
            msg, situation.heading_rad, self.config.actions.forward_speed_mps
        )
        obs = self.observation.sample(pair_estimators, self.goal)  # every decision
        if recorded is not None:
            self.compared += 1
            self.matches += self.policy.act(obs, situation) == recorded
            self.decisions.append(obs)

    def _estimate(self, msg: mavlink.MAVLink_message) -> None:
        sysid = msg.get_srcSystem()
        est = self.estimators.get(sysid)
        if est is None:
            return
        est.feed(msg)
        if not est.initialised:
            return
        t = est.time_s  # the vehicle's own clock (tlog stamps may run at another pace)
        if msg.get_type() == "GPS_RAW_INT":
            p = est.pos_ned_m
            track = self.tracks[sysid]
            track.t_s.append(t)
            track.n_m.append(float(p[0]))
            track.e_m.append(float(p[1]))
            track.d_m.append(float(p[2]))
        if t >= self.next_sample[sysid] and est.attitude_rad is not None:
            self.next_sample[sysid] = t + self.config.actions.period_s
            state = self.states[sysid].sample(est, self.goal, est.attitude_rad[2])
            self.rows.append([round(t, 3), sysid, *[float(v) for v in state]])


def _estimators_start(messages: list[tuple[float, mavlink.MAVLink_message]]) -> int:
    """Where the estimators start. A master's logs (it sent setpoints): where its own did,
    once its own autopilot had confirmed its GCS failsafe (Mission.prepare starts them right
    after, every stream asked for having come); otherwise their histories differ, and a
    decision near a tie goes the other way. Other logs, or a master's without those
    confirmations: from the start."""
    if not any(
        m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.get_srcComponent() != AUTOPILOT_COMPID
        for _, m in messages
    ):
        return 0
    # Each parameter the master sets, under its name of any release (4.7's, or the older).
    wanted = set(gcs_failsafe_params(0, 0.0))
    old_names = {RENAMED_IN_4_7.get(name, name): name for name in wanted}
    confirmed: dict[int, set[str]] = {}
    for i, (_, m) in enumerate(messages):
        if m.get_type() != "PARAM_VALUE" or m.get_srcComponent() != AUTOPILOT_COMPID:
            continue
        name = old_names.get(m.param_id, m.param_id)
        seen = confirmed.setdefault(m.get_srcSystem(), set())
        if name in wanted:
            seen.add(name)
            if seen == wanted:
                return i + 1
    return 0


def _origin(
    messages: list[tuple[float, mavlink.MAVLink_message]], logs: list[Path]
) -> tuple[GeoOrigin, list[int]]:
    """Home of each vehicle (HOME_POSITION, else its first 3D fix); the origin is their mean."""
    homes: dict[int, tuple[float, float, float]] = {}
    first_fix: dict[int, tuple[float, float, float]] = {}
    gps_senders: set[int] = set()
    for _, msg in messages:
        if msg.get_srcComponent() != AUTOPILOT_COMPID:
            continue
        kind, sysid = msg.get_type(), msg.get_srcSystem()
        if kind == "HOME_POSITION" and sysid not in homes:
            homes[sysid] = home_of(msg)
        elif kind == "GPS_RAW_INT":
            gps_senders.add(sysid)
            if msg.fix_type >= GPS_FIX_3D and sysid not in first_fix:
                first_fix[sysid] = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
    names = ", ".join(str(p) for p in logs)
    if not gps_senders:
        raise UserError(f"no vehicle in {names} sends GPS_RAW_INT: nothing to estimate")
    vehicles = sorted(s for s in gps_senders if s in first_fix)
    if not vehicles:
        raise UserError(
            f"no GPS fix in {names}: the vehicles' GPS never reported a 3D fix, so their "
            "positions cannot be estimated"
        )
    return GeoOrigin.midpoint([homes.get(s, first_fix[s]) for s in vehicles]), vehicles


def _write_csv(path: Path, columns: list[str], rows: list[list[float]]) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(columns)
            writer.writerows(rows)
    except OSError as exc:
        raise UserError(f"cannot write into {path.parent}: {exc.strerror}") from None
