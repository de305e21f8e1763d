"""The carried object: a point mass on two spring-damper tethers, simulated in plain Python.

Each tether pulls only under tension. The object rests on flat ground at d = 0 until the
tethers lift it. It drops (the tethers are released) when a tension exceeds the limit, or when
it touches the ground again after lift-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightsim.world_config import PayloadConfig

G_MPS2 = 9.80665
GROUND_FRICTION = 0.6  # Coulomb coefficient of the object on the ground

Vec3 = tuple[float, float, float]


@dataclass
class PayloadStep:
    """What one physics step of the object produced."""

    force_on_drone_ned_n: tuple[Vec3, Vec3]
    tension_n: tuple[float, float]
    event: str | None  # "lifted", "dropped: tension", "dropped: ground contact" or None


class Payload:
    def __init__(self, config: PayloadConfig, start_ned_m: Vec3) -> None:
        self.config = config
        self.pos_ned_m = list(start_ned_m)
        self.vel_ned_mps = [0.0, 0.0, 0.0]
        self.attached = True
        self.lifted = False
        self.tension_n = (0.0, 0.0)

    @property
    def on_ground(self) -> bool:
        return self.pos_ned_m[2] >= 0.0

    def _tether(self, attach_pos: Vec3, attach_vel: Vec3) -> tuple[float, Vec3]:
        """Tension (N) and the unit vector from the object toward the attach point."""
        p, v = self.pos_ned_m, self.vel_ned_mps
        rn, re, rd = attach_pos[0] - p[0], attach_pos[1] - p[1], attach_pos[2] - p[2]
        length = math.sqrt(rn * rn + re * re + rd * rd)
        stretch = length - self.config.tether_length_m
        if stretch <= 0.0 or length == 0.0:
            return 0.0, (0.0, 0.0, 0.0)
        un, ue, ud = rn / length, re / length, rd / length
        rate = (
            (attach_vel[0] - v[0]) * un + (attach_vel[1] - v[1]) * ue + (attach_vel[2] - v[2]) * ud
        )
        cfg = self.config
        tension = cfg.tether_stiffness_n_per_m * stretch + cfg.tether_damping_n_s_per_m * rate
        return max(tension, 0.0), (un, ue, ud)

    def step(
        self, dt_s: float, attach: tuple[tuple[Vec3, Vec3], tuple[Vec3, Vec3]] | None
    ) -> PayloadStep:
        """Advance by ``dt_s`` with the two attach points' (position, velocity) held fixed.

        ``attach`` may be None once the object has dropped.
        """
        cfg = self.config
        h = dt_s / cfg.substeps
        mass = cfg.mass_kg
        drag = cfg.drag_n_s_per_m
        sum_t1 = sum_t2 = 0.0
        f1 = f2 = (0.0, 0.0, 0.0)
        event: str | None = None
        p, v = self.pos_ned_m, self.vel_ned_mps
        for _ in range(cfg.substeps):
            if self.attached and attach is not None:
                t1, u1 = self._tether(*attach[0])
                t2, u2 = self._tether(*attach[1])
            else:
                t1 = t2 = 0.0
                u1 = u2 = (0.0, 0.0, 0.0)
            if max(t1, t2) > cfg.tension_limit_n:
                self.attached = False
                event = "dropped: tension"
                t1 = t2 = 0.0
            fn = t1 * u1[0] + t2 * u2[0] - drag * v[0]
            fe = t1 * u1[1] + t2 * u2[1] - drag * v[1]
            fd = t1 * u1[2] + t2 * u2[2] - drag * v[2] + mass * G_MPS2
            v[0] += fn / mass * h
            v[1] += fe / mass * h
            v[2] += fd / mass * h
            p[0] += v[0] * h
            p[1] += v[1] * h
            p[2] += v[2] * h
            if p[2] >= 0.0:
                self._ground_contact(h)
            sum_t1 += t1
            sum_t2 += t2
            f1 = (-t1 * u1[0], -t1 * u1[1], -t1 * u1[2])
            f2 = (-t2 * u2[0], -t2 * u2[1], -t2 * u2[2])
        height_m = -p[2]
        if not self.lifted and height_m > cfg.liftoff_height_m:
            self.lifted = True
            event = event or "lifted"
        elif self.lifted and self.attached and p[2] >= 0.0:
            self.attached = False
            event = "dropped: ground contact"
        self.tension_n = (sum_t1 / cfg.substeps, sum_t2 / cfg.substeps)
        return PayloadStep((f1, f2), self.tension_n, event)

    def _ground_contact(self, h: float) -> None:
        p, v = self.pos_ned_m, self.vel_ned_mps
        p[2] = 0.0
        v[2] = min(v[2], 0.0)
        speed = math.hypot(v[0], v[1])
        slow = GROUND_FRICTION * G_MPS2 * h
        if speed <= slow:
            v[0] = v[1] = 0.0
        else:
            v[0] -= v[0] / speed * slow
            v[1] -= v[1] / speed * slow
