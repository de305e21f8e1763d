"""``mav-master fly``: the whole mission of the pair, decided by one policy on the master.

Wait for both drones to be healthy, take both off together, decide an action every period and
re-send the setpoints between decisions, hold at the goal, land both. If either drone's
telemetry goes stale, or anything is refused, hold both in BRAKE, then land them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot import Mode
from mav_master.actions import HOLD, Action, WheelSpeeds, setpoints, wheel_speeds
from mav_master.config import MasterConfig
from mav_master.estimator import FAST_STREAMS, DroneEstimator, PaperState
from mav_master.pair_link import MissionError, PairLink
from mav_master.policies import Policy, Situation, formation_heading

ABORT_HOLD_S = 2.0  # BRAKE this long before landing after an abort
LAND_TIMEOUT_S = 120.0


@dataclass
class FlightLog:
    """What the mission did, for the summary and ``--stats``."""

    actions: list[tuple[float, str, float]] = field(default_factory=list)  # (t, action, d)
    decision_cpu_s: float = 0.0
    delivered: bool = False
    aborted: str | None = None
    takeoff_s: float | None = None
    goal_s: float | None = None

    def as_dict(self, link: PairLink) -> dict[str, object]:
        decisions = len(self.actions)
        return {
            "delivered": self.delivered,
            "aborted": self.aborted,
            "decisions": decisions,
            "cpu_per_decision_us": 1e6 * self.decision_cpu_s / decisions if decisions else None,
            "ekf_cpu_per_message_us": (
                1e6 * link.ekf_cpu_s / link.ekf_messages if link.ekf_messages else None
            ),
            "flight_time_s": (
                None
                if self.takeoff_s is None or self.goal_s is None
                else self.goal_s - self.takeoff_s
            ),
            "actions": [{"t_s": t, "action": a, "d_m": d} for t, a, d in self.actions],
        }


class Mission:
    def __init__(
        self,
        config: MasterConfig,
        link: PairLink,
        policy: Policy,
        goal_ned_m: np.ndarray,
        report: Callable[[str], None] = print,
    ) -> None:
        self.config = config
        self.link = link
        self.policy = policy
        self.goal_ned_m = goal_ned_m
        self.report = report
        self.log = FlightLog()
        self.both = (link.master_sysid, link.slave_sysid)
        self._states = {s: PaperState() for s in self.both}

    def run(self) -> FlightLog:
        try:
            self._prepare()
            self._take_off()
            self._to_goal()
            self._land()
            self.log.delivered = True
        except MissionError as exc:
            self.log.aborted = str(exc)
            self.report(f"abort: {exc}")
            self._abort()
        return self.log

    # --- phases -----------------------------------------------------------------------------

    def _prepare(self) -> None:
        link, cfg = self.link, self.config
        self.report("waiting for both drones: GPS fix, home, estimator")
        interval_us = 1e6 / cfg.estimator.imu_rate_hz
        link.wait_until(lambda: len(link.homes) == 2, cfg.mission.ready_timeout_s, "both homes")
        for msg_id in FAST_STREAMS:
            link.command(self.both, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        link.start_estimators()
        sigma = cfg.mission.ready_pos_sigma_m

        def healthy() -> bool:
            return all(
                link.gps_fix.get(s, 0) >= 3
                and link.estimators[s].initialised
                and link.estimators[s].attitude_rad is not None
                and link.estimators[s].pos_sigma_m < sigma
                for s in self.both
            )

        link.wait_until(healthy, cfg.mission.ready_timeout_s, "a converged estimate")

    def _take_off(self) -> None:
        link, alt = self.link, self.config.mission.takeoff_alt_m
        self.report(f"GUIDED, arm and take off both to {alt:g} m")
        link.command(self.both, mavlink.MAV_CMD_DO_SET_MODE, 1, int(Mode.GUIDED))
        link.command(self.both, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        link.command(self.both, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)
        self.log.takeoff_s = link.time_s
        link.wait_until(
            lambda: all(-link.estimators[s].pos_ned_m[2] > alt - 0.4 for s in self.both),
            60.0,
            f"both at {alt:g} m",
        )

    def observation(self) -> np.ndarray:
        """The paper's 14-D input: the master's 7-D state, then the slave's (§II.C.1)."""
        return np.concatenate(
            [self._states[s].sample(self.link.estimators[s], self.goal_ned_m) for s in self.both]
        )

    def situation(self) -> Situation:
        return Situation.of(self._estimators(), self.goal_ned_m, self.config)

    def _to_goal(self) -> None:
        link, cfg = self.link, self.config
        period, resend = cfg.actions.period_s, 1.0 / cfg.actions.resend_hz
        deadline = link.time_s + cfg.mission.max_flight_s
        next_decision = next_send = link.time_s
        speeds = HOLD
        while True:
            link.poll()
            self._check_links()
            situation = self.situation()
            if situation.distance_m < cfg.mission.goal_radius_m:
                break
            if link.time_s > deadline:
                raise MissionError(f"no goal after {cfg.mission.max_flight_s:g} s")
            if link.time_s >= next_decision:
                started = time.process_time()
                action = self.policy.act(self.observation(), situation)
                speeds = wheel_speeds(action, cfg.actions)
                self._send(speeds, situation.heading_rad)
                self.log.decision_cpu_s += time.process_time() - started
                self.log.actions.append((link.time_s, action.name.lower(), situation.distance_m))
                self.report(
                    f"t = {link.time_s:6.1f} s  {Action(action).name.lower():7s} "
                    f"d = {situation.distance_m:5.1f} m"
                )
                next_decision += period
                next_send = link.time_s + resend
            elif link.time_s >= next_send:
                self._send(speeds, situation.heading_rad)
                next_send = link.time_s + resend
        self.log.goal_s = link.time_s
        self.report(f"goal reached at t = {link.time_s:.1f} s; holding {cfg.mission.settle_s:g} s")
        until = link.time_s + cfg.mission.settle_s
        while link.time_s < until:
            self._send(HOLD, formation_heading(self._estimators()))
            link.sleep(resend)
            self._check_links()

    def _land(self) -> None:
        self.report("landing both")
        self.link.command(self.both, mavlink.MAV_CMD_NAV_LAND)
        self.link.wait_until(
            lambda: not any(self.link.armed.get(s, True) for s in self.both),
            LAND_TIMEOUT_S,
            "both disarmed",
        )

    def _abort(self) -> None:
        """Hold both in BRAKE, then land; best effort, each step on its own."""
        link = self.link
        try:
            for mode in (Mode.BRAKE, Mode.LAND):
                for sysid in self.both:
                    link.send(
                        sysid,
                        mavlink.MAVLink_command_long_message(
                            sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, int(mode), 0, 0, 0, 0, 0
                        ),
                    )
                link.sleep(ABORT_HOLD_S)
        except MissionError as exc:
            self.report(f"abort: could not finish the hold and landing ({exc})")
            return
        self.report("abort: both drones told to land")

    # --- helpers ----------------------------------------------------------------------------

    def _send(self, speeds: WheelSpeeds, heading_rad: float) -> None:
        ms = int(self.link.time_s * 1000)
        for sysid, msg in zip(
            self.both, setpoints(speeds, heading_rad, *self.both, ms), strict=True
        ):
            self.link.send(sysid, msg)

    def _estimators(self) -> list[DroneEstimator]:
        return [self.link.estimators[s] for s in self.both]

    def _check_links(self) -> None:
        stale = self.link.stale()
        if stale:
            raise MissionError(f"telemetry from drone {stale[0]} is stale")
