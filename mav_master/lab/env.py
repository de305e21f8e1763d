"""``MasterSlaveCarry-v0``: the paper's task as a Gymnasium environment.

It runs the flightsim world in-process and in lockstep, and flies it with the mission of
``mav-master fly`` itself (readiness, take-off, decision periods with their re-sends, the goal
test, the origin), over the in-process ``SimBus`` instead of sockets: both autopilots, the
sensors, the master's EKF and the action mapping are a live flight's, and every command and
telemetry message passes through MAVLink encode and decode. The observation is
the paper's 14-D state (master then slave, §II.C.1); the action is one of the three of
§II.B.1, or, for two independent learners, each drone's own forward/backward.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium
import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.copter_params import CopterParams, load_parm
from flightsim.config.sim_params import gps_glitch_settings
from flightsim.config.world_config import WorldConfig, load_world
from flightsim.world.world import World
from mav_common.geo import off_segment_m
from mav_master.config import MasterConfig, StateConfig, load_master
from mav_master.lab import worlds
from mav_master.lab.learner_config import LearnerConfig, load_learner
from mav_master.lab.reward import distance_reward, shaping
from mav_master.lab.sim_bus import SimBus
from mav_master.link.pair_link import MissionError, PairLink
from mav_master.mission.flight_watch import outcome_of
from mav_master.mission.mission import Mission
from mav_master.mission.outcome import Outcome
from mav_master.policy.actions import Action, WheelSpeeds, wheel_speeds
from mav_master.policy.policies import Situation

ENV_ID = "MasterSlaveCarry-v0"
# Streams neither the estimator nor the episode reads: switched off, for speed.
UNREAD_STREAMS = (
    mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_RAW_IMU,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
    mavlink.MAVLINK_MSG_ID_SIMSTATE,
)
FAILURE_EVENTS = ("drone_collision", "payload_touch", "payload_dropped", "drone_ground")
# The outcomes of an episode the master aborted: a live mission's faults, each a failure.
ABORTS = (Outcome.POSITION_FAULT, Outcome.PAIR_FAULT, Outcome.DROPPED, Outcome.ABORTED)


@dataclasses.dataclass(frozen=True)
class GpsGlitch:
    """A glitch the env makes on drone ``sysid``'s GPS, ``after_s`` into the flight (from the
    end of the take-off), and holds to the episode's end: its fixes ``north_m``, ``east_m``
    off (SIM_GPS1_GLTCH_X, _Y)."""

    sysid: int
    after_s: float
    north_m: float
    east_m: float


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
        # The mission builds its state in the frame the learner learns in.
        self.master = dataclasses.replace(
            master or load_master(), state=StateConfig(self.learner.scenario.frame)
        )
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
        self.world_draw: worlds.WorldDraw | None = None

    # --- episode ----------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode: the goal, the start heading, the world's noise seed and (learner.toml's
        ``[randomize]``) its wind, object and GPS, drawn from ``seed`` (``options`` may fix any
        of the first three: ``goal_ned_m``, ``heading_deg``, ``world_seed``;
        ``goal_distance_max_m`` draws the goal nearer than the scenario's farthest, for a
        curriculum; ``gps_glitch``, a ``GpsGlitch`` to make), the pair on the ground, then the
        mission's readiness and take-off. A fault the master finds on the way is the
        episode's outcome, at its first step."""
        super().reset(seed=seed)
        sc, mission = self.learner.scenario, self.master.mission
        options = options or {}
        rng = self.np_random
        heading_deg = float(rng.uniform(-sc.start_heading_max_deg, sc.start_heading_max_deg))
        bearing = math.radians(heading_deg + rng.uniform(-1, 1) * sc.goal_bearing_max_deg)
        farthest = min(options.get("goal_distance_max_m", math.inf), sc.goal_distance_max_m)
        distance = float(rng.uniform(sc.goal_distance_min_m, max(farthest, sc.goal_distance_min_m)))
        drawn = (distance * math.cos(bearing), distance * math.sin(bearing), -mission.takeoff_alt_m)
        world_seed = int(rng.integers(2**31))
        randomize = self.learner.randomize
        self.world_draw = (
            worlds.draw(randomize, self.world_config, rng) if randomize.enabled else None
        )
        world_config = (
            self.world_config
            if self.world_draw is None
            else worlds.apply(self.world_draw, self.world_config)
        )
        self.goal_ned_m = np.array(options.get("goal_ned_m", drawn))
        self.heading_deg = float(options.get("heading_deg", heading_deg))
        airborne = mission.takeoff_alt_m if self.start == "airborne" else None
        self.world = World(
            world_config,
            self.copter,
            seed=options.get("world_seed", world_seed),
            heading_deg=self.heading_deg,
            airborne_alt_m=airborne,
        )
        link = self.master.link
        self.link = PairLink(self.master, SimBus(self.world, (link.sysid, link.compid)))
        self.mission = Mission(self.master, self.link, self.goal_ned_m)
        for msg_id in UNREAD_STREAMS:
            self.link.command(self.mission.both, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1)
        self.glitch: GpsGlitch | None = options.get("gps_glitch")
        self._glitch_made_s: float | None = None
        self.fault: str | None = None  # the mission error that ended the episode
        self._fault_outcome: Outcome | None = None
        try:
            self.mission.prepare()
            if self.start == "ground":
                self.mission.take_off()
        except MissionError as error:
            self._fault(error)
        self._flight_s = self.link.time_s
        self.steps = 0
        # From the world's start: a drop in the take-off ends the episode at its first step.
        self._events_seen = 0
        self._d_history = [self._distance_m()]
        self._start_mid = self._truth_midpoint()
        self._last_mid = self._start_mid
        self._path_m = 0.0
        self._swing_m = 0.0
        self._off_course_m = 0.0
        self._started_s = self.world.time_s
        return self.mission.observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One decision period of the mission, flown with ``action``; a fault the master
        finds ends the episode with it as the outcome (``ABORTS``)."""
        outcome = self._fault_outcome
        if outcome is None:
            try:
                outcome = self.mission.fly_period(self._speeds(action), self._watch)
            except MissionError as error:
                outcome = self._fault(error)
        self.steps += 1
        d = self._distance_m()
        self._d_history.append(d)
        rc = self.learner.reward
        if outcome is Outcome.GOAL:
            reward = rc.goal_reward
        elif outcome is Outcome.FAILURE or outcome in ABORTS:
            reward = rc.collision
        else:
            radius = self.master.mission.goal_radius_m
            reward = distance_reward(max(d, radius), rc, radius) + shaping(self._d_history, rc)
        terminated = outcome is not None
        truncated = not terminated and self.steps >= self.learner.scenario.max_steps
        info = self._info()
        info["outcome"] = outcome or (Outcome.TIMEOUT if truncated else None)
        return self.mission.observation(), float(reward), terminated, truncated, info

    # --- the loop's parts -------------------------------------------------------------------

    def _fault(self, error: MissionError) -> Outcome:
        self.fault = str(error)
        self._fault_outcome = outcome_of(error)
        return self._fault_outcome

    def _watch(self) -> Outcome | None:
        """After every read of the links: the glitch made when due, the truth's path, swing
        and distance off course, and the episode's ends that only the world knows (a
        collision, touch or drop; out of the area)."""
        glitch = self.glitch
        if glitch and self._glitch_made_s is None and self._flown_s() >= glitch.after_s:
            self._make_glitch(glitch)
        mid = self._truth_midpoint()
        self._path_m += math.dist(self._last_mid, mid)
        self._last_mid = mid
        self._swing_m = max(self._swing_m, self._swing())
        off_m = off_segment_m(mid, self._start_mid, tuple(self.goal_ned_m[:2]))
        self._off_course_m = max(self._off_course_m, off_m)
        for event in self.world.events[self._events_seen :]:
            if event.kind in FAILURE_EVENTS:
                return Outcome.FAILURE
        self._events_seen = len(self.world.events)
        if math.hypot(*self.situation().midpoint_ne_m) > self.learner.scenario.area_radius_m:
            return Outcome.OUT_OF_AREA
        return None

    def _flown_s(self) -> float:
        """Since the take-off ended."""
        return self.link.time_s - self._flight_s

    def _make_glitch(self, glitch: GpsGlitch) -> None:
        index = self.mission.both.index(glitch.sysid)
        lat_deg = self.world_config.home.lat_deg
        for name, value in gps_glitch_settings(glitch.north_m, glitch.east_m, lat_deg).items():
            self.world.set_param(index, name, value)
        self._glitch_made_s = self.link.time_s

    def _speeds(self, action: Any) -> WheelSpeeds:
        cfg = self.master.actions
        if self.action_mode == "master":
            return wheel_speeds(Action(int(action)), cfg)
        left, right = (1.0 if int(a) == 0 else -1.0 for a in action)
        if left == right:
            return WheelSpeeds(left * cfg.forward_speed_mps, right * cfg.forward_speed_mps, 0.0)
        return wheel_speeds(Action.RIGHT if left > 0 else Action.LEFT, cfg)

    # --- what the master knows, and the truth ---------------------------------------------

    def situation(self) -> Situation:
        return self.mission.situation()

    def _distance_m(self) -> float:
        """The estimated midpoint's horizontal distance to the goal, as a live mission tests it.

        The pair's actions are horizontal (the autopilots hold the altitude), so the goal is
        reached over it, whatever the estimate's altitude error.
        """
        return self.situation().distance_m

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
            "off_course_m": self._off_course_m,
            "fault": self.fault,
            **self._alarms(),
            "world": None if self.world_draw is None else dataclasses.asdict(self.world_draw),
        }

    def _alarms(self) -> dict[str, Any]:
        """What the master named against what the env made: each GPS glitch named (drone,
        time, metres off), those named where none was made, and whether a drop it named
        left the object on its tethers."""
        geometry = self.link.pair.geometry
        named = [] if geometry is None else [e for e in geometry.events if e.glitch]
        made, made_s = self.glitch, self._glitch_made_s
        false = [
            e
            for e in named
            if made is None or made_s is None or e.sysid != made.sysid or e.t_s < made_s
        ]
        return {
            "gps_glitch_made_s": None if made_s is None else made_s - self._flight_s,
            "gps_glitches_named": [(e.sysid, e.t_s - self._flight_s, e.off_m) for e in named],
            "false_gps_glitches": len(false),
            "false_drop": self._fault_outcome is Outcome.DROPPED
            and self.world.payload.state != "dropped",
            "false_pair_fault": self._fault_outcome is Outcome.PAIR_FAULT,
        }


gymnasium.register(id=ENV_ID, entry_point="mav_master.lab.env:MasterSlaveCarryEnv")
