"""The mission of the pair, decided by one policy on the master: the same code in flight and
in training.

Wait for both drones to be healthy, take both off together, fly one decision period at a time
(the setpoints re-sent between decisions), hold at the goal, land both. Commands are re-sent
until answered, and are safe to repeat. If drone 2 goes unheard (the radio link), hold both
until it is heard again, then carry on. If it stays unheard past ``radio_lost_land_s``, if
the own autopilot goes unheard, if either estimate is lost, or if anything is refused, the
mission aborts and the pair comes down together (pair_descent.py).
``mav-master fly`` runs ``Mission.fly`` over sockets; ``MasterSlaveCarry-v0`` runs
``prepare``, ``take_off`` and ``fly_period`` over the in-process ``SimBus``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import Mode, mode_params
from mav_master.config import MasterConfig
from mav_master.estimation.estimator import (
    DroneEstimator,
    PairObservation,
    formation_heading,
)
from mav_master.link.pair_link import MissionError, PairLink
from mav_master.mission.flight_watch import FlightWatch
from mav_master.mission.formation import corrections, height_correction_mps
from mav_master.mission.mission_record import record
from mav_master.mission.outcome import Outcome
from mav_master.mission.pair_descent import LAND_TIMEOUT_S, PairDescent
from mav_master.mission.pair_failsafe import PairFaultError
from mav_master.mission.preflight import Preflight
from mav_master.policy.actions import (
    HOLD,
    PeriodGrid,
    WheelSpeeds,
    setpoints,
    velocity_setpoint,
    wheel_speeds,
)
from mav_master.policy.policies import Policy, Situation

TAKEOFF_TIMEOUT_S = 60.0
CLIMB_GAIN_PER_S = 1.0  # the take-off's climb slows to this times the height to go
SLACK_REACHED_M = 0.2  # both this close below takeoff_slack_alt_m: the climb together begins


@dataclass(frozen=True)
class Progress:
    """One step of the mission, for a person (``text``) and for a program (``as_json``)."""

    # waiting, take-off, flying, radio lost, radio back, at the goal, landing, landed, abort
    phase: str
    t_s: float
    text: str
    action: str | None = None
    d_m: float | None = None

    def as_json(self) -> str:
        return json.dumps({k: v for k, v in asdict(self).items() if v is not None})


@dataclass
class FlightLog:
    """What the mission did, for the summary and ``--stats``."""

    actions: list[tuple[float, str, float]] = field(default_factory=list)  # (t, action, d)
    delivered: bool = False
    aborted: str | None = None
    # A drone that left the master's control: which, what, when.
    fault: dict[str, object] | None = None
    takeoff_s: float | None = None
    goal_s: float | None = None
    # Each GPS glitch the pair's geometry found, and each fix that fitted again.
    gps_events: list[dict[str, object]] = field(default_factory=list)

    def as_dict(self, link: PairLink) -> dict[str, object]:
        decisions = len(self.actions)
        cpu = link.cpu
        ekf = [part for part in cpu.calls if part.startswith("ekf")]
        span_s = None if link.first_time_s is None else link.time_s - link.first_time_s
        return {
            "delivered": self.delivered,
            "aborted": self.aborted,
            "fault": self.fault,
            # attached, lifted, dropped or set down: as the drones' shares of it tell.
            "object": link.pair.object.state,
            "gps_events": self.gps_events,
            "decisions": decisions,
            "cpu_per_decision_us": (
                1e6 * cpu.seconds["decision"] / decisions if decisions else None
            ),
            "ekf_cpu_per_message_us": (
                1e6 * sum(cpu.seconds[k] for k in ekf) / sum(cpu.calls[k] for k in ekf)
                if ekf
                else None
            ),
            "cpu": cpu.as_dict(span_s),
            "radio_dropped": dict(link.transport.dropped),
            # Each command asked of a drone, and how many times it was sent: re-sends the rest.
            "commands": dict(link.commands),
            "command_sends": dict(link.sends),
            "resends": sum(link.sends.values()) - sum(link.commands.values()),
            "lag_max_s": {
                str(s): max((lag for _, sysid, lag in link.lags_s if sysid == s), default=None)
                for s in (link.master_sysid, link.slave_sysid)
            },
            # The own autopilot's release, as its AUTOPILOT_VERSION says.
            "firmware": str(link.requests[link.master_sysid].firmware or "unknown"),
            "goal_s": self.goal_s,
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
        goal_ned_m: np.ndarray,
        report: Callable[[Progress], None] = lambda progress: None,
    ) -> None:
        self.config = config
        self.link = link
        self.goal_ned_m = goal_ned_m
        self.report = report
        self.log = FlightLog()
        self.both = (link.master_sysid, link.slave_sysid)
        self._observation = PairObservation(config.state.frame)
        self.phase = "ground"  # ground, take-off, flight: how an abort brings the pair down
        self._periods = PeriodGrid(config.actions.period_s)
        self._descent = PairDescent(config, link, self._say)
        self._watch = FlightWatch(
            config, link, self._say, lambda: self._send(HOLD), self.log.gps_events
        )

    def fly(self, policy: Policy) -> FlightLog:
        """The whole mission; a MissionError on the way aborts it to a hold and a landing."""
        try:
            self.prepare()
            self.take_off()
            self._record(policy)
            self._to_goal(policy)
            self._settle()
            self._land()
            self.log.delivered = True
        except PairFaultError as fault:
            self.log.aborted = str(fault)
            self.log.fault = {"drone": fault.sysid, "what": fault.what, "t_s": fault.t_s}
            self._say("pair failsafe", f"pair failsafe: {fault}")
            if fault.taken_over:
                self._descent.follow_down(fault)
            else:
                self._descent.abort(self.phase)
        except MissionError as exc:
            self.log.aborted = str(exc)
            self._say("abort", f"abort: {exc}")
            self._descent.abort(self.phase)
        return self.log

    # --- phases -----------------------------------------------------------------------------

    def _record(self, policy: Policy) -> None:
        """The goal, the policy and the state frame, said into the own autopilot's link as the
        pair sets off toward the goal: replay takes the setpoints after it as decisions."""
        link = self.link
        name = Path(policy.name).name
        goal = tuple(float(v) for v in self.goal_ned_m)
        for msg in record(goal, name, self.config.state.frame, int(link.time_s * 1000)):
            link.send(link.master_sysid, msg)

    def prepare(self) -> None:
        """The checks before the take-off (preflight.py)."""
        Preflight(self.config.mission, self.link, self._say).run()

    def take_off(self) -> None:
        """GUIDED, arm and take off both to ``takeoff_slack_alt_m``, where the tethers are
        still slack; then climb together (``_climb_together``) to ``takeoff_alt_m``."""
        link, mission = self.link, self.config.mission
        alt = mission.takeoff_alt_m
        self._say("take-off", f"GUIDED, arm and take off both to {alt:g} m")
        self.phase = "take-off"
        link.command(self.both, mavlink.MAV_CMD_DO_SET_MODE, *mode_params(Mode.GUIDED))
        link.command(self.both, mavlink.MAV_CMD_DO_CHANGE_SPEED, 2, mission.takeoff_climb_mps)
        link.command(self.both, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        slack_m = mission.takeoff_slack_alt_m
        link.command(self.both, mavlink.MAV_CMD_NAV_TAKEOFF, *(0, 0, 0, 0, 0, 0, slack_m))
        self.log.takeoff_s = link.time_s
        link.wait_until(
            lambda: (
                self._takeoff_heard()
                and all(h > slack_m - SLACK_REACHED_M for h in self._heights())
            ),
            TAKEOFF_TIMEOUT_S,
            f"both at {slack_m:g} m",
        )
        self._climb_together(alt)
        self.phase = "flight"

    def _climb_together(self, alt_m: float) -> None:
        """Both up to ``alt_m`` by velocity setpoints, each by its own height (its autopilot's)
        and share of the object: the one ahead, by ``takeoff_height_gap_m`` or by
        ``takeoff_share_gap_n`` more of the object at a height no lower, holds until the other
        has caught up. A drone climbing alone would snatch the object off by its tether."""
        link, mission = self.link, self.config.mission
        self._say("take-off", f"both at {mission.takeoff_slack_alt_m:g} m: climbing together")
        top_m = alt_m - mission.takeoff_tolerance_m
        resend_s = 1.0 / self.config.actions.resend_hz
        give_up_s = link.time_s + TAKEOFF_TIMEOUT_S
        up_mps = dict.fromkeys(self.both, 0.0)  # each drone's climb, as last sent
        while True:
            heights = dict(zip(self.both, self._heights(), strict=True))
            if all(h > top_m for h in heights.values()):
                return
            if link.time_s > give_up_s:
                raise MissionError(f"not both at {alt_m:g} m within {TAKEOFF_TIMEOUT_S:g} s")
            loads = {s: link.pair.loads[s].load_n for s in self.both}
            ms = round(link.time_s * 1000)
            across = self._across(formation_heading(self._estimators()))
            for (sysid, other), (dn, de, _) in zip(
                (self.both, self.both[::-1]), across, strict=True
            ):
                ahead = heights[sysid] - heights[other] > mission.takeoff_height_gap_m or (
                    loads[sysid] - loads[other] > mission.takeoff_share_gap_n
                    and heights[sysid] >= heights[other]
                )
                # Slowing over the last metre, so as to stop together at the top: from where
                # the drone will be when this setpoint reaches it, its height having come a
                # round trip late (drone 2's, over a slow radio, by a second or more).
                coming_m = heights[sysid] + up_mps[sysid] * link.round_trip_s(sysid)
                to_go_m = max(alt_m - coming_m, 0.0)
                up = 0.0 if ahead else min(mission.takeoff_climb_mps, to_go_m * CLIMB_GAIN_PER_S)
                up_mps[sysid] = up
                link.send(sysid, velocity_setpoint(sysid, (dn, de, -up), 0.0, ms))
            until_s = link.time_s + resend_s
            while link.time_s < until_s:
                link.poll()
                self._takeoff_heard()
                self._watch.watch_object(landing=False)

    def _takeoff_heard(self) -> bool:
        """Drone 2 unheard for ``takeoff_radio_lost_s`` in the take-off: its relay holds it,
        and the own drone climbing on alone would stretch the tethers: MissionError."""
        link = self.link
        since_s = link.last_seen_s.get(link.slave_sysid, link.time_s)
        if link.time_s - since_s > self.config.mission.takeoff_radio_lost_s:
            raise MissionError(
                f"radio link to drone {link.slave_sysid} lost during the take-off "
                f"(unheard since t = {since_s:.1f} s)"
            )
        return True

    def _heights(self) -> list[float]:
        """Each drone's height above home, as its autopilot measures it."""
        return [self.link.heights_m.get(s, 0.0) for s in self.both]

    def observation(self) -> np.ndarray:
        """The paper's 14-D input for the next decision."""
        return self._observation.sample(self._estimators(), self.goal_ned_m)

    def situation(self) -> Situation:
        return Situation.of(self._estimators(), self.goal_ned_m, self.config)

    def fly_period(
        self, speeds: WheelSpeeds, watch: Callable[[], Outcome | None] = lambda: None
    ) -> Outcome | None:
        """One decision period (on the ``PeriodGrid``): send ``speeds``, re-send them at
        ``resend_hz``, read the links.

        Returns ``Outcome.GOAL`` once the estimated midpoint is within the goal radius, or what
        ``watch`` (asked after every read) returns first; None when the period ends.
        """
        link, actions = self.link, self.config.actions
        end_s = self._periods.begin(link.time_s) - 1e-9
        next_send_s = link.time_s
        while link.time_s < end_s:
            if link.time_s >= next_send_s - 1e-9:
                self._send(speeds)
                next_send_s += 1.0 / actions.resend_hz
            link.poll()
            self._watch.check()
            outcome = watch()
            if outcome is not None:
                return outcome
            if self.situation().distance_m < self.config.mission.goal_radius_m:
                return Outcome.GOAL
        return None

    def _to_goal(self, policy: Policy) -> None:
        link, cfg = self.link, self.config
        deadline_s = link.time_s + cfg.mission.max_flight_s
        while True:
            if link.time_s > deadline_s:
                raise MissionError(f"no goal after {cfg.mission.max_flight_s:g} s")
            with link.cpu.part("decision"):
                situation = self.situation()
                action = policy.act(self.observation(), situation)
                speeds = wheel_speeds(action, cfg.actions)
            name, d_m = action.name.lower(), situation.distance_m
            self.log.actions.append((link.time_s, name, d_m))
            text = f"t = {link.time_s:6.1f} s  {name:7s} d = {d_m:5.1f} m"
            self._say("flying", text, action=name, d_m=d_m)
            if self.fly_period(speeds) is Outcome.GOAL:
                break
        self.log.goal_s = link.time_s

    def _settle(self) -> None:
        link, settle_s = self.link, self.config.mission.settle_s
        self._say("at the goal", f"goal reached at t = {link.time_s:.1f} s; holding {settle_s:g} s")
        resend_s = 1.0 / self.config.actions.resend_hz
        until = link.time_s + settle_s
        while link.time_s < until:
            self._send(HOLD)
            link.sleep(resend_s)
            self._watch.check()

    def _land(self) -> None:
        """Both land; a delivery only once the shares have told the object set down."""
        link = self.link
        self._say("landing", "landing both")
        link.command(self.both, mavlink.MAV_CMD_NAV_LAND)

        def down() -> bool:
            self._watch.watch_object(landing=True)
            return not any(link.armed.get(s, True) for s in self.both)

        link.wait_until(down, LAND_TIMEOUT_S, "both disarmed")
        self._say("landed", "both landed and disarmed")
        if link.pair.object.state != "set down":
            raise MissionError(
                f"the object was not seen set down (it is {link.pair.object.state}: "
                f"{link.pair.object.why or 'no share measured'})"
            )

    # --- helpers ----------------------------------------------------------------------------

    def _say(self, phase: str, text: str, **fields: object) -> None:
        self.report(Progress(phase, self.link.time_s, text, **fields))

    def _send(self, speeds: WheelSpeeds) -> None:
        heading = formation_heading(self._estimators())
        ms = round(self.link.time_s * 1000)  # the autopilot's own millisecond, exactly
        shape = self._shape(heading)
        msgs = setpoints(speeds, heading, *self.both, ms, shape)
        for sysid, msg in zip(self.both, msgs, strict=True):
            self.link.send(sysid, msg)

    def _across(self, heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """Each drone's correction toward the pair's shape (formation.py)."""
        cfg = self.config
        return corrections(
            *self._estimators(), heading_rad, cfg.actions.separation_m, cfg.formation
        )

    def _shape(self, heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """The pair's shape, and each drone at the carrying height by its own autopilot's."""
        shape = self._across(heading_rad)
        for sysid, correction in zip(self.both, shape, strict=True):
            height_m = self.link.heights_m.get(sysid)
            if height_m is not None:
                alt_m = self.config.mission.takeoff_alt_m
                correction[2] = height_correction_mps(height_m, alt_m, self.config.formation)
        return shape

    def _estimators(self) -> list[DroneEstimator]:
        return [self.link.pair.estimators[s] for s in self.both]
