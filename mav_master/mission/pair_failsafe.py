"""The pair-level failsafe: two drones on one object are one aircraft, so when either leaves
the master's control in flight, both come down together.

``ControlWatch`` looks, after every read of the links, at what each drone reports:

- a mode the master did not command: a ground station's (RTL, LAND, LOITER...) or a
  failsafe's, its STATUSTEXT saying so (GCS, EKF, battery); a failsafe's text alone too;
- a drone disarmed in the air;
- its GPS without a 3D fix (its own EKF failsafe lands it a few seconds later);
- a motor working much harder than the other three (SERVO_OUTPUT_RAW): a weak motor or
  propeller.

Drone 2 in BRAKE is its relay's failsafe (frames lost in a row), which the mission itself
undoes; telemetry lost and an estimate lost are the mission's own (mission.py).

A fault names the drone, what happened and when. A drone that something else took over (a
ground station, a failsafe) stays that one's: the other *follows* it down (``Follower``): in
GUIDED, at its velocity plus a correction toward its place beside it as it was when the fault
began, height for height, so that the tethers stay as they were; once it is low, landed or
disarmed, the follower lands too. A drone that is still the master's (no fix, a weak motor)
is landed at once, with the other beside it, in the mission's abort.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import GPS_FIX_3D, Mode
from mav_master.config import PairFailsafeConfig
from mav_master.link.pair_link import MissionError, PairLink

# ArduCopter's words in a failsafe's STATUSTEXT (events.cpp, ekf_check.cpp, AP_BattMonitor),
# "... Cleared" apart.
FAILSAFE_WORDS = ("Failsafe", "EKF variance", "Battery 1 is", "Thrust Loss")
TEXT_THEN_MODE_S = 1.5  # the HEARTBEAT's 1 s interval, and a little


class PairFaultError(MissionError):
    """Drone ``sysid`` left the master's control; ``taken_over``: by something that now
    flies it (a ground station, a failsafe), which the other drone follows down."""

    def __init__(self, sysid: int, what: str, t_s: float, taken_over: bool) -> None:
        super().__init__(f"drone {sysid} {what} at t = {t_s:.1f} s")
        self.sysid = sysid
        self.what = what
        self.t_s = t_s
        self.taken_over = taken_over


class ControlWatch:
    """Finds the first drone that leaves the master's control, in flight."""

    def __init__(self, link: PairLink, config: PairFailsafeConfig) -> None:
        self.link = link
        self.config = config
        self._texts_seen = 0
        self._failsafe_text: dict[int, tuple[float, str]] = {}  # each drone's first, and when
        # Each drone's motor verdict, as of its newest SERVO_OUTPUT_RAW: (that one's time, it).
        self._motors: dict[int, tuple[float, str | None]] = {}

    def check(self) -> PairFaultError | None:
        link = self.link
        for t_s, sysid, _, text in link.texts[self._texts_seen :]:
            if any(w in text for w in FAILSAFE_WORDS) and "Cleared" not in text:
                self._failsafe_text.setdefault(sysid, (t_s, text))
        self._texts_seen = len(link.texts)
        for sysid in (link.master_sysid, link.slave_sysid):
            if sysid in link.stale():
                continue  # the mission rides that out, or aborts
            said = self._failsafe_text.get(sysid)
            mode = link.modes.get(sysid)
            allowed = (Mode.GUIDED, Mode.BRAKE) if sysid == link.slave_sysid else (Mode.GUIDED,)
            if mode is not None and mode not in allowed:
                why = f" ({said[1]})" if said else ", not by the master"
                what = f"switched to {Mode(mode).name}{why}"
                return PairFaultError(sysid, what, link.time_s, taken_over=True)
            # A failsafe's text comes before the HEARTBEAT that shows its mode; a warning
            # that no mode follows within a heartbeat's interval, the master answers itself.
            if said is not None and link.time_s - said[0] > TEXT_THEN_MODE_S:
                return PairFaultError(sysid, f"said {said[1]!r}", link.time_s, False)
            if link.armed.get(sysid) is False:
                return PairFaultError(sysid, "disarmed in the air", link.time_s, taken_over=True)
            if link.gps_fix.get(sysid, GPS_FIX_3D) < GPS_FIX_3D:
                return PairFaultError(sysid, "lost its GPS fix", link.time_s, taken_over=False)
            weak = self._weak_motor(sysid)
            if weak is not None:
                return PairFaultError(sysid, weak, link.time_s, taken_over=False)
        return None

    def _weak_motor(self, sysid: int) -> str | None:
        """A motor whose output, averaged over ``motor_window_s`` up to the newest report, is
        ``motor_imbalance_pwm`` above the mean of the other three's; judged once a report."""
        kept = self.link.motor_pwm.get(sysid)
        if not kept:
            return None
        newest_s = kept[-1][0]
        judged = self._motors.get(sysid)
        if judged is None or judged[0] != newest_s:
            judged = self._motors[sysid] = (newest_s, self._judge_motors(kept, newest_s))
        return judged[1]

    def _judge_motors(
        self, kept: Iterable[tuple[float, tuple[int, ...]]], now_s: float
    ) -> str | None:
        cfg = self.config
        samples = [pwm for t_s, pwm in kept if now_s - t_s <= cfg.motor_window_s]
        if len(samples) < 3:
            return None
        means = [statistics.fmean(motor) for motor in zip(*samples, strict=True)]
        for i, mean in enumerate(means):
            others = statistics.fmean(means[:i] + means[i + 1 :])
            if mean - others > cfg.motor_imbalance_pwm:
                return (
                    f"has a weak motor: motor {i + 1} at {mean:.0f} us, "
                    f"the others at {others:.0f} us (SERVO_OUTPUT_RAW)"
                )
        return None


@dataclass
class Follower:
    """Drone ``sysid`` follows drone ``leader`` down, keeping its place beside it."""

    link: PairLink
    config: PairFailsafeConfig
    sysid: int
    leader: int

    def __post_init__(self) -> None:
        ours, theirs = self._estimate(self.sysid), self._estimate(self.leader)
        self.offset_ne_m = (ours[0][0] - theirs[0][0], ours[0][1] - theirs[0][1])

    def _estimate(self, sysid: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        estimator = self.link.pair.estimators[sysid]
        return tuple(estimator.pos_ned_m), tuple(estimator.vel_ned_mps)

    def leader_down(self) -> bool:
        """The leader is low, on the ground or disarmed: time for the follower to land."""
        link, leader = self.link, self.leader
        height_m = -link.pair.estimators[leader].pos_ned_m[2]
        return (
            link.armed.get(leader) is False
            or link.landed_states.get(leader) == mavlink.MAV_LANDED_STATE_ON_GROUND
            or height_m < self.config.follow_land_height_m
        )

    def velocity_ned_mps(self) -> tuple[float, float, float]:
        """The leader's velocity, plus the correction toward the follower's place beside it
        and at its height; no faster than ``follow_max_speed_mps``, and down no faster than
        ``follow_max_descent_mps``."""
        (pn, pe, pd), (vn, ve, vd) = self._estimate(self.leader)
        (qn, qe, qd), _ = self._estimate(self.sysid)
        k = self.config.follow_gain_per_s
        wanted = (
            vn + k * (pn + self.offset_ne_m[0] - qn),
            ve + k * (pe + self.offset_ne_m[1] - qe),
            min(vd + k * (pd - qd), self.config.follow_max_descent_mps),
        )
        speed = math.hypot(*wanted)
        limit = self.config.follow_max_speed_mps
        return wanted if speed <= limit else tuple(v * limit / speed for v in wanted)
