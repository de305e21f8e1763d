"""``MasterSlaveCarry-v0``: the paper's task as a Gymnasium environment.

It runs the flightsim world in-process and in lockstep: both autopilots, the sensors, the
master's EKF and the same action mapping as a live flight, with every command and every
telemetry message passing through MAVLink encode and decode (``SimBus``). The observation is
the paper's 14-D state (master then slave, §II.C.1); the action is one of the three of
§II.B.1, or, for two independent learners, each drone's own forward/backward.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot import Mode
from flightsim.copter_params import CopterParams, load_parm
from flightsim.errors import FlightsimError
from flightsim.geo import GeoOrigin
from flightsim.world import World
from flightsim.world_config import WorldConfig, load_world
from mav_master.actions import Action, WheelSpeeds, setpoints, wheel_speeds
from mav_master.config import MasterConfig, load_master
from mav_master.estimator import FAST_STREAMS, DroneEstimator, PaperState
from mav_master.learner_config import LearnerConfig, load_learner
from mav_master.policies import Situation, formation_heading
from mav_master.reward import distance_reward, shaping
from mav_master.sim_bus import SimBus

ENV_ID = "MasterSlaveCarry-v0"
POLL_S = 0.02  # simulated time between telemetry reads inside an action period
SYSIDS = (1, 2)  # the master's drone (left), the slave's (right)
# Streams neither the estimator nor the episode reads: switched off, for speed.
UNREAD_STREAMS = (
    mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_RAW_IMU,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
    mavlink.MAVLINK_MSG_ID_SIMSTATE,
)
FAILURE_EVENTS = ("drone_collision", "payload_touch", "payload_dropped", "drone_ground")


class MasterSlaveCarryEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(
        self,
        learner: LearnerConfig | None = None,
        master: MasterConfig | None = None,
        world: WorldConfig | None = None,
        copter: CopterParams | None = None,
        action_mode: str = "master",
        start: str | None = None,
    ) -> None:
        self.learner = learner or load_learner()
        self.master = master or load_master()
        self.world_config = world or load_world()
        self.copter = copter or load_parm()
        if action_mode not in ("master", "wheels"):
            raise ValueError("action_mode is 'master' or 'wheels'")
        self.action_mode = action_mode
        self.start = start or self.learner.scenario.start
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (14,), np.float32)
        self.action_space = (
            gymnasium.spaces.Discrete(3)
            if action_mode == "master"
            else gymnasium.spaces.MultiDiscrete([2, 2])  # per drone: 0 forward, 1 backward
        )
        self.world: World | None = None
        self._in_episode = False  # path and swing are measured from the first action on

    # --- episode ----------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._in_episode = False
        sc = self.learner.scenario
        rng = self.np_random
        heading_deg = float(rng.uniform(-sc.start_heading_max_deg, sc.start_heading_max_deg))
        bearing = math.radians(heading_deg + rng.uniform(-1, 1) * sc.goal_bearing_max_deg)
        distance = float(rng.uniform(sc.goal_distance_min_m, sc.goal_distance_max_m))
        self.goal_ned_m = np.array(
            [distance * math.cos(bearing), distance * math.sin(bearing), -sc.start_alt_m]
        )
        airborne = sc.start_alt_m if self.start == "airborne" else None
        self.world = World(
            self.world_config,
            self.copter,
            seed=int(rng.integers(2**31)),
            heading_deg=heading_deg,
            airborne_alt_m=airborne,
        )
        self.bus = SimBus(self.world)
        self._request_streams()
        self.estimators: dict[int, DroneEstimator] = {}
        self._homes: dict[int, tuple[float, float, float]] = {}
        self._await(lambda: len(self._homes) == 2, 30.0)
        (la1, lo1, al1), (la2, lo2, al2) = self._homes[1], self._homes[2]
        origin = GeoOrigin((la1 + la2) / 2, (lo1 + lo2) / 2, (al1 + al2) / 2)
        self.estimators = {s: DroneEstimator(self.master.estimator, origin) for s in SYSIDS}
        self._await(self._estimates_ready, 30.0)
        if self.start == "ground":
            self._take_off(sc.start_alt_m)
        self._states = {s: PaperState() for s in SYSIDS}
        self.steps = 0
        self._events_seen = len(self.world.events)
        self._d_history = [self._distance_m()]
        self._start_mid = self._truth_midpoint()
        self._path_m = 0.0
        self._swing_m = 0.0
        self._started_s = self.world.time_s
        self._in_episode = True
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        speeds = self._speeds(action)
        cfg = self.master.actions
        period_end = self.world.time_s + cfg.period_s - 1e-9
        next_send = self.world.time_s
        outcome = None
        while self.world.time_s < period_end and outcome is None:
            if self.world.time_s >= next_send - 1e-9:
                self._send(speeds)
                next_send += 1.0 / cfg.resend_hz
            self._advance(POLL_S)
            outcome = self._outcome()
        self.steps += 1
        d = self._distance_m()
        self._d_history.append(d)
        rc = self.learner.reward
        if outcome == "goal":
            reward = rc.goal_reward
        elif outcome == "failure":
            reward = rc.collision
        else:
            reward = distance_reward(max(d, rc.goal_radius_m), rc) + shaping(self._d_history, rc)
        terminated = outcome is not None
        truncated = not terminated and self.steps >= self.learner.scenario.max_steps
        info = self._info()
        info["outcome"] = outcome or ("timeout" if truncated else None)
        return self._observation(), float(reward), terminated, truncated, info

    # --- the loop's parts -------------------------------------------------------------------

    def _advance(self, seconds: float) -> None:
        before = self._truth_midpoint() if self._in_episode else None
        for msg in self.bus.run(seconds, POLL_S):
            sysid = msg.get_srcSystem()
            kind = msg.get_type()
            if kind == "HOME_POSITION":
                self._homes[sysid] = (
                    msg.latitude / 1e7,
                    msg.longitude / 1e7,
                    msg.altitude / 1e3,
                )
            estimator = self.estimators.get(sysid)
            if estimator is not None:
                estimator.feed(msg)
        if before is not None:
            after = self._truth_midpoint()
            self._path_m += math.dist(before, after)
            self._swing_m = max(self._swing_m, self._swing())

    def _await(self, done, timeout_s: float) -> None:  # noqa: ANN001
        end = self.world.time_s + timeout_s
        while not done():
            if self.world.time_s > end:
                raise FlightsimError(
                    f"the simulated pair was not ready after {timeout_s:g} s of simulated time"
                )
            self._advance(0.1)

    def _request_streams(self) -> None:
        """The IMU and attitude at the estimator's rate, as a live mission asks; nothing unread."""
        interval_us = 1e6 / self.master.estimator.imu_rate_hz
        wanted = {msg_id: interval_us for msg_id in FAST_STREAMS}
        wanted.update({msg_id: -1.0 for msg_id in UNREAD_STREAMS})
        for msg_id, interval in wanted.items():
            for sysid in SYSIDS:
                self._command(sysid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval))

    def _command(self, sysid: int, command: int, params: tuple[float, ...]) -> None:
        padded = (*params, *(0.0,) * (7 - len(params)))
        replies = self.bus.send(mavlink.MAVLink_command_long_message(sysid, 1, command, 0, *padded))
        acks = [r for r in replies if r.get_type() == "COMMAND_ACK"]
        if not acks or acks[-1].result != mavlink.MAV_RESULT_ACCEPTED:
            raise FlightsimError(f"simulated drone {sysid} refused command {command}")

    def _estimates_ready(self) -> bool:
        sigma = self.master.mission.ready_pos_sigma_m
        return all(
            e.initialised and e.attitude_rad is not None and e.pos_sigma_m < sigma
            for e in self.estimators.values()
        )

    def _take_off(self, alt_m: float) -> None:
        """GUIDED, arm and take off both, as commands through MAVLink."""
        commands = (
            (mavlink.MAV_CMD_DO_SET_MODE, (1, int(Mode.GUIDED))),
            (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),
            (mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, alt_m)),
        )
        for command, params in commands:
            for sysid in SYSIDS:
                self._command(sysid, command, params)
        self._await(
            lambda: all(-e.pos_ned_m[2] > alt_m - 0.4 for e in self.estimators.values()), 60.0
        )

    def _speeds(self, action: Any) -> WheelSpeeds:
        cfg = self.master.actions
        if self.action_mode == "master":
            return wheel_speeds(Action(int(action)), cfg)
        left, right = (1.0 if int(a) == 0 else -1.0 for a in action)
        if left == right:
            return WheelSpeeds(left * cfg.forward_speed_mps, right * cfg.forward_speed_mps, 0.0)
        return wheel_speeds(Action.RIGHT if left > 0 else Action.LEFT, cfg)

    def _send(self, speeds: WheelSpeeds) -> None:
        heading = formation_heading([self.estimators[s] for s in SYSIDS])
        for msg in setpoints(speeds, heading, *SYSIDS, int(self.world.time_s * 1000)):
            self.bus.send(msg)

    def _outcome(self) -> str | None:
        for event in self.world.events[self._events_seen :]:
            if event.kind in FAILURE_EVENTS:
                return "failure"
        self._events_seen = len(self.world.events)
        if self._distance_m() < self.learner.reward.goal_radius_m:
            return "goal"
        if math.hypot(*self.situation().midpoint_ne_m) > self.learner.scenario.area_radius_m:
            return "out of area"
        return None

    # --- what the master knows, and the truth ---------------------------------------------

    def situation(self) -> Situation:
        return Situation.of([self.estimators[s] for s in SYSIDS], self.goal_ned_m, self.master)

    def _distance_m(self) -> float:
        """The estimated midpoint's horizontal distance to the goal, as a live mission tests it.

        The pair's actions are horizontal (the autopilots hold the altitude), so the goal is
        reached over it, whatever the estimate's altitude error.
        """
        return self.situation().distance_m

    def _observation(self) -> np.ndarray:
        return np.concatenate(
            [self._states[s].sample(self.estimators[s], self.goal_ned_m) for s in SYSIDS]
        )

    def _truth_midpoint(self) -> tuple[float, float]:
        a, b = self.world.world_position_ned_m(0), self.world.world_position_ned_m(1)
        return (a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0

    def _swing(self) -> float:
        """The object's horizontal offset from the pair's midpoint (m)."""
        n, e = self._truth_midpoint()
        p = self.world.payload.pos_ned_m
        return math.hypot(p[0] - n, p[1] - e)

    def _info(self) -> dict[str, Any]:
        world = self.world
        mid = self._truth_midpoint()
        straight = math.dist(self._start_mid, self.goal_ned_m[:2]) if self.steps else 0.0
        return {
            "time_s": world.time_s - self._started_s,
            "goal_ned_m": self.goal_ned_m.tolist(),
            "truth_midpoint_ne_m": mid,
            "truth_distance_m": math.dist(mid, self.goal_ned_m[:2]),
            "payload_ned_m": list(world.payload.pos_ned_m),
            "payload_attached": world.payload.attached,
            "events": [(e.time_s, e.kind, e.detail) for e in world.events],
            "path_m": self._path_m,
            "straight_m": straight,
            "peak_swing_m": self._swing_m,
        }


gymnasium.register(id=ENV_ID, entry_point="mav_master.env:MasterSlaveCarryEnv")
