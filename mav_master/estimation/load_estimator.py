"""Each drone's share of the object's weight, from what its autopilot already reports, and
what the shares tell of the object.

The messages are ArduCopter's own, so the estimate is the same on the real firmware:

- SERVO_OUTPUT_RAW: the four motor outputs, PWM between MOT_PWM_MIN and MOT_PWM_MAX, each
  a thrust ``thrust_lin_n u + thrust_quad_n u^2`` at output u (0..1);
- SCALED_IMU: the specific force, which is thrust and every outside force over the mass;
- ATTITUDE: to turn the force the thrust does not explain into NED.

The outside force in body axes is the mass times the specific force, less the thrust (along
-z); its down component is what the tether pulls (air drag is mostly level). The median of
the last ``median_samples`` such pulls goes into a filterpy Kalman filter, one random-walk
state per drone, at each SERVO_OUTPUT_RAW. The median is there because the three streams are
sampled apart: over the radio, each drone 2 stream at 10 Hz, an output is paired with an IMU
sample 60 ms older, and a motor output's momentary dip then reads as a pull of minus 4 N.

``ObjectWatch`` reads both shares: *attached* on the ground, *lifted* once both carry more
than ``lifted_n``, then *dropped* (in flight: either share) or *set down* (landing: both)
once they stay below ``dropped_fraction`` of an even share of what the pair carried, for
``dropped_confirm_s`` in flight (gusts hold a light object's share low for seconds) and
``confirm_s`` landing. What the pair carries follows the shares' sum, but never beyond what it
weighed once the lift-off's snatch had faded (``WEIGHED_AFTER_S``): the object does not grow,
and a share that gusts drive up must not make the other's look like a drop.
Set down, it stays so for the rest of the landing. In flight, a drone riding
``lower_m`` below the other carries less of the object by the tethers' geometry, as in a
take-off's climb when the other is ahead: its low share is not a drop.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

import numpy as np
from filterpy.kalman import KalmanFilter
from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

from mav_master.config import LoadConfig

G_MPS2 = 9.80665
CARRIED_TAU_S = 2.0  # what the pair carries follows the shares' sum this slowly (a lift-off's
# snatch, in the first second, fades from it)
WEIGHED_AFTER_S = 2.0 * CARRIED_TAU_S  # the object is weighed this long after the lift-off


class LoadEstimator:
    """The down pull on one drone (N) beyond its own weight: its share of the object."""

    def __init__(self, config: LoadConfig) -> None:
        self.config = config
        self.kf = KalmanFilter(dim_x=1, dim_z=1)
        self.kf.x = np.zeros((1, 1))
        self.kf.P *= 100.0
        self.kf.H = np.ones((1, 1))
        self.kf.R *= config.measurement_noise_n**2
        self.initialised = False
        self.time_s: float | None = None  # the drone's clock at the last measurement
        self._attitude: tuple[float, float, float] | None = None
        self._force_frd_mps2: tuple[float, float, float] | None = None
        self._pulls_n: deque[float] = deque(maxlen=config.median_samples)

    @property
    def load_n(self) -> float:
        return float(self.kf.x[0, 0])

    def feed(self, msg: MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self._attitude = (msg.roll, msg.pitch, msg.yaw)
        elif kind == "SCALED_IMU":
            self._force_frd_mps2 = tuple(
                a * G_MPS2 / 1000.0 for a in (msg.xacc, msg.yacc, msg.zacc)
            )
        elif kind == "SERVO_OUTPUT_RAW" and self._attitude and self._force_frd_mps2:
            outputs = (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw)
            self._measure(msg.time_usec / 1e6, self.pull_down_n(outputs))

    def thrust_n(self, pwm: tuple[int, ...]) -> float:
        cfg = self.config
        span = cfg.pwm_max - cfg.pwm_min
        total = 0.0
        for p in pwm:
            u = min(max((p - cfg.pwm_min) / span, 0.0), 1.0)
            total += cfg.thrust_lin_n * u + cfg.thrust_quad_n * u * u
        return total

    def pull_down_n(self, pwm: tuple[int, ...]) -> float:
        """The outside force's down component now: the tether's pull, and any drag's."""
        m = self.config.drone_mass_kg
        fx, fy, fz = self._force_frd_mps2
        bx, by, bz = m * fx, m * fy, m * fz + self.thrust_n(pwm)
        roll, pitch, _ = self._attitude
        # The down row of the body-to-NED rotation.
        return (
            -math.sin(pitch) * bx
            + math.sin(roll) * math.cos(pitch) * by
            + math.cos(roll) * math.cos(pitch) * bz
        )

    def _measure(self, t_s: float, pull_n: float) -> None:
        self._pulls_n.append(pull_n)
        pull_n = statistics.median(self._pulls_n)
        if not self.initialised:
            self.kf.x[0, 0] = pull_n
            self.kf.P[0, 0] = self.config.measurement_noise_n**2
            self.initialised = True
        else:
            dt = max(t_s - (self.time_s or t_s), 0.0)
            self.kf.predict(Q=np.array([[self.config.process_noise_n2ps * dt]]))
            self.kf.update(pull_n)
        self.time_s = t_s


class ObjectWatch:
    """The object's state as both shares tell it: "attached", "lifted", "dropped" or
    "set down" (see the module)."""

    def __init__(self, config: LoadConfig, estimators: dict[int, LoadEstimator]) -> None:
        self.config = config
        self.estimators = estimators
        self.state = "attached"
        # What the pair carries, once lifted, and the time it was last followed: each drone's
        # share is judged against an even share of it (the pair keeps its shape,
        # mission/formation.py).
        self.carried_n = 0.0
        self._carried_at_s = 0.0
        self._lifted_s = 0.0
        self.weighed_n = math.inf  # what the pair carried WEIGHED_AFTER_S into the lift
        self._crossing_since_s: float | None = None  # the shares crossing toward a change
        self.why = ""  # the shares that made the last change

    def update(self, t_s: float, landing: bool, heights_m: dict[int, float]) -> str | None:
        """The new state, if it changed now; ``landing``: the pair is coming down, so the
        shares falling is the object set down, not dropped. ``heights_m``: each drone's."""
        if not all(e.initialised for e in self.estimators.values()):
            return None
        cfg = self.config
        loads = {s: e.load_n for s, e in self.estimators.items()}
        if self.state == "attached" or (self.state == "set down" and not landing):
            if not self._held(t_s, all(load > cfg.lifted_n for load in loads.values())):
                return None
            self.carried_n, self._carried_at_s = sum(loads.values()), t_s
            self._lifted_s, self.weighed_n = t_s, math.inf
            return self._change("lifted", loads)
        if self.state != "lifted":
            return None
        even_n = self.carried_now_n / len(loads)
        low = [s for s, load in loads.items() if load < cfg.dropped_fraction * even_n]
        if not landing:
            top_m = max(heights_m.values(), default=0.0)
            low = [s for s in low if heights_m.get(s, top_m) > top_m - cfg.lower_m]
        if not low:
            self._follow(t_s, sum(loads.values()))
        if not self._held(t_s, bool(low), cfg.confirm_s if landing else cfg.dropped_confirm_s):
            return None
        if landing:
            return self._change("set down", loads) if len(low) == len(loads) else None
        return self._change("dropped", loads)

    @property
    def carried_now_n(self) -> float:
        """What the pair carries now, each share judged against an even share of it."""
        return min(self.carried_n, self.weighed_n)

    def _held(self, t_s: float, crossing: bool, hold_s: float | None = None) -> bool:
        """The shares have been ``crossing`` toward a change for ``hold_s`` (default:
        ``confirm_s``)."""
        if not crossing:
            self._crossing_since_s = None
            return False
        if self._crossing_since_s is None:
            self._crossing_since_s = t_s
        return t_s - self._crossing_since_s >= (self.config.confirm_s if hold_s is None else hold_s)

    def _follow(self, t_s: float, total_n: float) -> None:
        """What the pair carries follows the shares' sum, over CARRIED_TAU_S."""
        a = min(max(t_s - self._carried_at_s, 0.0) / CARRIED_TAU_S, 1.0)
        self.carried_n += a * (total_n - self.carried_n)
        self._carried_at_s = t_s
        if self.weighed_n == math.inf and t_s - self._lifted_s >= WEIGHED_AFTER_S:
            self.weighed_n = self.carried_n

    def _change(self, state: str, loads: dict[int, float]) -> str:
        self.state, self._crossing_since_s = state, None
        self.why = ", ".join(
            f"drone {s} {load:.1f} N"
            + (f" of {self.carried_now_n / len(loads):.1f} N" if state != "lifted" else "")
            for s, load in loads.items()
        )
        return state
