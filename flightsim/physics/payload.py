"""The carried object: a point mass on two spring-damper tethers, simulated in plain Python.

Each tether pulls only under tension. The object rests on flat ground at d = 0 until the
tethers lift it. Its state is one of three words:

- *attached*: on its tethers, carried or waiting to be lifted;
- *set down*: back on the ground after a lift, slower than ``set_down_speed_mps``, still on
  its tethers (a landing, or a delivery at the goal); lifting it again makes it attached;
- *dropped*: the tethers released, by a tension over the limit or by an impact with the
  ground faster than ``set_down_speed_mps``; or one tether cut (``cut``), the object then
  swinging from the other.
"""

from __future__ import annotations

import math
from math import hypot  # Python's, also when compiled (payload.pxd)

from flightsim.config.world_config import PayloadConfig

G_MPS2 = 9.80665
GROUND_FRICTION = 0.6  # Coulomb coefficient of the object on the ground

Vec3 = tuple[float, float, float]
NO_PULL: tuple[Vec3, Vec3] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
# One tether's end on a drone: its position (m) and velocity (m/s), NED, flat.
TetherEnd = tuple[float, float, float, float, float, float]


class Payload:
    def __init__(self, config: PayloadConfig, start_ned_m: Vec3) -> None:
        self.config = config
        self.pos_ned_m = list(start_ned_m)
        self.vel_ned_mps = [0.0, 0.0, 0.0]
        self.attached = True
        self.lifted = False  # off the ground since its last lift-off
        self.set_down = False
        self.cut1 = self.cut2 = False  # each tether cut: it pulls no more
        self.tension_n = (0.0, 0.0)
        self.force_on_drone_ned_n: tuple[Vec3, Vec3] = NO_PULL

    @property
    def on_ground(self) -> bool:
        return self.pos_ned_m[2] >= 0.0

    @property
    def state(self) -> str:
        """ "attached", "set down" or "dropped" (see the module's docstring)."""
        if not self.attached or self.cut1 or self.cut2:
            return "dropped"
        return "set down" if self.set_down else "attached"

    def step(
        self, dt_s: float, ends: tuple[TetherEnd, TetherEnd] | None, air_ned_mps: Vec3
    ) -> str | None:
        """Advance by ``dt_s`` with the two tether ends held fixed (None once the object has
        dropped), its drag against air moving at ``air_ned_mps``; returns the event of the
        step, if any: "lifted", "set_down", "dropped: tension" or "dropped: ground contact".
        ``tension_n`` and ``force_on_drone_ned_n`` (the pull on each drone) are the step's."""
        cfg = self.config
        substeps = cfg.substeps
        h = dt_s / substeps
        mass = cfg.mass_kg
        drag = cfg.drag_n_s_per_m
        weight_n = mass * G_MPS2
        limit_n = cfg.tension_limit_n
        length_m = cfg.tether_length_m
        stiffness = cfg.tether_stiffness_n_per_m
        damping = cfg.tether_damping_n_s_per_m
        sum_t1 = sum_t2 = 0.0
        t1 = t2 = 0.0
        un1 = ue1 = ud1 = un2 = ue2 = ud2 = 0.0
        event: str | None = None
        impact_mps = 0.0  # the fastest descent that met the ground in this step
        air_n, air_e, air_d = air_ned_mps
        p, v = self.pos_ned_m, self.vel_ned_mps
        for _ in range(substeps):
            if self.attached and ends is not None:
                t1, un1, ue1, ud1 = _tether(p, v, ends[0], length_m, stiffness, damping)
                t2, un2, ue2, ud2 = _tether(p, v, ends[1], length_m, stiffness, damping)
                if self.cut1:
                    t1 = 0.0
                if self.cut2:
                    t2 = 0.0
                if t1 > limit_n or t2 > limit_n:
                    self.attached = False
                    event = "dropped: tension"
                    t1 = t2 = 0.0
            else:
                t1 = t2 = 0.0
                un1 = ue1 = ud1 = un2 = ue2 = ud2 = 0.0
            vn, ve, vd = v
            vn += (t1 * un1 + t2 * un2 - drag * (vn - air_n)) / mass * h
            ve += (t1 * ue1 + t2 * ue2 - drag * (ve - air_e)) / mass * h
            vd += (t1 * ud1 + t2 * ud2 - drag * (vd - air_d) + weight_n) / mass * h
            p[0] += vn * h
            p[1] += ve * h
            p[2] += vd * h
            v[0] = vn
            v[1] = ve
            v[2] = vd
            if p[2] >= 0.0:
                impact_mps = max(impact_mps, vd)
                self._ground_contact(h)
            sum_t1 += t1
            sum_t2 += t2
        if not self.lifted and -p[2] > cfg.liftoff_height_m:
            self.lifted, self.set_down = True, False
            event = event or "lifted"
        elif self.lifted and self.attached and p[2] >= 0.0:
            self.lifted = False
            if impact_mps > cfg.set_down_speed_mps:
                self.attached = False
                event = "dropped: ground contact"
            else:
                self.set_down = True
                event = "set_down"
        # A released tether pulls no more: its last pull must not stay on the drone.
        self.force_on_drone_ned_n = (
            ((-t1 * un1, -t1 * ue1, -t1 * ud1), (-t2 * un2, -t2 * ue2, -t2 * ud2))
            if self.attached
            else NO_PULL
        )
        self.tension_n = (sum_t1 / substeps, sum_t2 / substeps)
        return event

    def cut(self, tether: int) -> str | None:
        """Cut tether ``tether`` (0: drone 1's); returns the event, None if it was cut."""
        if (self.cut1, self.cut2)[tether]:
            return None
        if tether == 0:
            self.cut1 = True
        else:
            self.cut2 = True
        return f"dropped: tether {tether + 1} cut"

    def _ground_contact(self, h: float) -> None:
        p, v = self.pos_ned_m, self.vel_ned_mps
        p[2] = 0.0
        v[2] = min(v[2], 0.0)
        speed = hypot(v[0], v[1])
        slow = GROUND_FRICTION * G_MPS2 * h
        if speed <= slow:
            v[0] = v[1] = 0.0
        else:
            v[0] -= v[0] / speed * slow
            v[1] -= v[1] / speed * slow


def _tether(
    p: list[float],
    v: list[float],
    end: TetherEnd,
    length_m: float,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
) -> tuple[float, float, float, float]:
    """One tether's tension (N) on the object at ``p`` moving at ``v``, and the unit vector
    (north, east, down) from the object toward the tether's ``end``."""
    en, ee, ed, evn, eve, evd = end
    rn, re, rd = en - p[0], ee - p[1], ed - p[2]
    length = math.sqrt(rn * rn + re * re + rd * rd)
    stretch = length - length_m
    if stretch <= 0.0 or length == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    un, ue, ud = rn / length, re / length, rd / length
    rate = (evn - v[0]) * un + (eve - v[1]) * ue + (evd - v[2]) * ud
    tension = stiffness_n_per_m * stretch + damping_n_s_per_m * rate
    return max(tension, 0.0), un, ue, ud
