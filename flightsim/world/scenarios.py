"""Seeded short scenarios of the world in the states that the pair's faults lead into, and
the physical properties that every physics step of each must keep.

A scenario starts with both drones hovering in GUIDED, the object hanging below them (or
resting on the ground, under a low pair), and then one of:

- *release*: a drone climbs or pulls away until the tethers pass a tension limit drawn at
  random, and the object is released;
- *drop*: a drone's motors stop (a forced disarm) at a random height, and it falls;
- *land and hover*, *land and climb*, *land and fly away*: a drone lands in LAND while the
  other hovers, climbs or flies away;
- *dragged*: a drone drops to the ground from low down, and the other drags it by the tether;
- *touch-down*: both descend in GUIDED at up to 3 m/s until they meet the ground, where
  their motors stop.

Half of them fly in a steady wind with turbulence. At every step, for each drone:

- every state is finite;
- disarmed (no thrust), its mechanical energy (translation, rotation, height, and what its
  ground contacts' springs hold) rises by no more than the work done on it by the tether,
  the air and its stopping propellers: the ground never gives energy;
- disarmed, it moves no faster than that energy allows: no faster than it could fall from
  where it was disarmed, plus what the tether and the air gave it.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightsim.config.copter_params import CopterParams
from flightsim.config.world_config import WorldConfig
from flightsim.physics.airframe import FT_M, G_MPS2, GROUND_REACTIONS_XML, LBF_N
from flightsim.world.world import Vehicle, World
from mav_common.protocol import Mode

KINDS = (
    "release",
    "drop",
    "land and hover",
    "land and climb",
    "land and fly away",
    "dragged",
    "touch-down",
)
SETTLE_S = 2.0  # simulated time flown after a scenario's last event
TARGET_EVERY_S = 0.5  # GUIDED velocity targets are sent again this often (GUID_TIMEOUT 3 s)
# What the energy balance may be off by, in joules: the work is summed once a step
# (trapezoidal), while JSBSim integrates the forces within it.
ENERGY_TOLERANCE_J = 0.05
# Below these speeds on the ground a drone rests: its contacts' springs are as estimated.
SETTLED_MPS = 0.2
SETTLED_RPS = 0.2
SLUG_KG = 14.5939029
SLUG_FT2_KG_M2 = 1.35581795
LBS_FT_NM = LBF_N * FT_M


@dataclass(frozen=True)
class Scenario:
    """One scenario, drawn from (seed, index): see the module's docstring for the kinds."""

    index: int
    kind: str
    alt_m: float  # the pair's starting height
    which: int  # the drone that lands, drops, climbs or is dragged (0 or 1)
    event_s: float  # when it begins to
    speed_mps: float  # the climb, the flight away or the descent
    bearing_rad: float  # where the other flies away to, or pulls
    tension_limit_n: float
    wind_ne_mps: tuple[float, float] | None  # None: still air

    @classmethod
    def draw(cls, seed: int, index: int) -> Scenario:
        rng = np.random.default_rng([seed, index])
        kind = KINDS[int(rng.integers(len(KINDS)))]
        low = kind.startswith("land") or kind in ("dragged", "touch-down")
        wind = None
        if rng.random() < 0.5:
            speed, towards = rng.uniform(0.0, 8.0), rng.uniform(0.0, 2 * math.pi)
            wind = (float(speed * math.cos(towards)), float(speed * math.sin(towards)))
        return cls(
            index=index,
            kind=kind,
            alt_m=float(rng.uniform(0.5, 3.0) if low else rng.uniform(0.5, 8.0)),
            which=int(rng.integers(2)),
            event_s=float(rng.uniform(0.5, 1.5)),
            speed_mps=float(rng.uniform(0.3, 3.0) if kind == "touch-down" else rng.uniform(0.5, 5)),
            bearing_rad=float(rng.uniform(0.0, 2 * math.pi)),
            tension_limit_n=float(rng.uniform(2.0, 15.0)),
            wind_ne_mps=wind,
        )

    def world_config(self, base: WorldConfig) -> WorldConfig:
        payload = dataclasses.replace(base.payload, tension_limit_n=self.tension_limit_n)
        config = dataclasses.replace(base, payload=payload)
        if self.wind_ne_mps is None:
            wind = dataclasses.replace(
                base.wind, velocity_ne_mps=(0.0, 0.0), turbulence_w20_mps=0.0
            )
        else:
            wind = dataclasses.replace(
                base.wind,
                velocity_ne_mps=self.wind_ne_mps,
                turbulence_w20_mps=math.hypot(*self.wind_ne_mps) / 2.0,
            )
        return dataclasses.replace(config, wind=wind)

    @property
    def duration_s(self) -> float:
        if self.kind.startswith("land"):
            return self.event_s + self.alt_m / 0.5 + 3.0 + SETTLE_S  # LAND_SPEED, detector
        if self.kind == "touch-down":
            return self.event_s + self.alt_m / self.speed_mps + SETTLE_S
        if self.kind == "drop":
            return self.event_s + math.sqrt(2.0 * self.alt_m / G_MPS2) + SETTLE_S
        return self.event_s + 3.0 + SETTLE_S  # release, dragged


@dataclass
class Findings:
    """What a run of scenarios found; ``ok`` when no property was broken."""

    scenarios: int = 0
    steps: int = 0
    non_finite: list[str] = dataclasses.field(default_factory=list)
    energy_gains: list[str] = dataclasses.field(default_factory=list)
    too_fast: list[str] = dataclasses.field(default_factory=list)
    max_energy_gain_j: float = 0.0
    max_disarmed_speed_mps: float = 0.0
    max_disarmed_speed_at: str = ""

    @property
    def ok(self) -> bool:
        return not (self.non_finite or self.energy_gains or self.too_fast)

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self) | {"ok": self.ok}


def _contacts() -> list[tuple[tuple[float, float, float], float]]:
    """Each ground contact's place in the body frame (forward, right, down; m) and its
    spring (N/m), from ground_reactions.xml (structural frame: aft, right, up)."""
    out = []
    for contact in ET.parse(GROUND_REACTIONS_XML).getroot().iter("contact"):
        x, y, z = (float(contact.findtext(f"location/{a}")) for a in "xyz")
        out.append(((-x, y, -z), float(contact.findtext("spring_coeff"))))
    return out


CONTACTS = _contacts()
# No contact touches the ground while the centre of gravity is higher than this, in any attitude.
CONTACTS_REACH_M = max(math.dist(place, (0.0, 0.0, 0.0)) for place, _ in CONTACTS)


class _Energy:
    """One drone's energy balance: its mechanical energy (with what its ground contacts'
    springs hold), and the work done on it."""

    def __init__(self, vehicle: Vehicle) -> None:
        fdm = vehicle.airframe.fdm
        nodes = fdm.get_property_manager()
        self._get = [
            nodes.get_node(name).get_double_value
            for name in (
                "velocities/u-fps",
                "velocities/v-fps",
                "velocities/w-fps",
                "velocities/p-rad_sec",
                "velocities/q-rad_sec",
                "velocities/r-rad_sec",
                "position/h-sl-meters",
                "position/h-agl-ft",
                "attitude/phi-rad",
                "attitude/theta-rad",
                *(f"forces/fb{a}-{s}-lbs" for s in ("prop", "external", "aero") for a in "xyz"),
                *(f"moments/{a}-{s}-lbsft" for s in ("prop", "external", "aero") for a in "lmn"),
            )
        ]
        self.mass_kg = fdm["inertia/mass-slugs"] * SLUG_KG
        self.inertia_kg_m2 = [fdm[f"inertia/i{a}{a}-slugs_ft2"] * SLUG_FT2_KG_M2 for a in "xyz"]
        self.work_j = 0.0  # by propellers, tether and air, since the start
        self._power_w = 0.0
        self.kinetic_j = self.energy_j = 0.0
        self.speed_mps = self.rate_rps = 0.0
        self.finite = True
        self.read(dt_s=0.0)
        self._start_j = self.energy_j
        self.lowest_excess_j = 0.0
        # The most the ground contacts' springs have held since they were last all free: an
        # impact's springs may give back what they held, and the step that meets the ground
        # presses them in before any force acts (JSBSim's contacts are penalty springs).
        self.pressed_j = 0.0
        self.disarmed_from: tuple[float, float] | None = None  # (energy, work) at the disarm

    def read(self, dt_s: float) -> None:
        """The state after a step of ``dt_s``: its energy, and the work of the step."""
        values = [get() for get in self._get]
        # A sum is finite only when every term is (the state's values are far from overflow).
        self.finite = math.isfinite(sum(values))
        u, v, w, p, q, r, h_sl_m, h_agl_ft, roll, pitch, *loads = values
        u, v, w = u * FT_M, v * FT_M, w * FT_M
        fx = loads[0] + loads[3] + loads[6]
        fy = loads[1] + loads[4] + loads[7]
        fz = loads[2] + loads[5] + loads[8]
        ml = loads[9] + loads[12] + loads[15]
        mm = loads[10] + loads[13] + loads[16]
        mn = loads[11] + loads[14] + loads[17]
        power_w = (fx * u + fy * v + fz * w) * LBF_N + (ml * p + mm * q + mn * r) * LBS_FT_NM
        self.work_j += 0.5 * (power_w + self._power_w) * dt_s
        self._power_w = power_w
        self.speed_mps = math.sqrt(u * u + v * v + w * w)
        self.rate_rps = math.sqrt(p * p + q * q + r * r)
        ixx, iyy, izz = self.inertia_kg_m2
        self.kinetic_j = 0.5 * self.mass_kg * self.speed_mps**2
        springs_j = _springs_j(h_agl_ft * FT_M, roll, pitch)
        self.pressed_j = max(self.pressed_j, springs_j) if springs_j > 0.0 else 0.0
        self.energy_j = (
            self.kinetic_j
            + 0.5 * (ixx * p * p + iyy * q * q + izz * r * r)
            + self.mass_kg * G_MPS2 * h_sl_m
            + springs_j
        )

    @property
    def settled(self) -> bool:
        """Clear of the ground, or at rest on it: its energy is then known to the joule."""
        return self.pressed_j == 0.0 or (
            self.speed_mps < SETTLED_MPS and self.rate_rps < SETTLED_RPS
        )

    @property
    def excess_j(self) -> float:
        """Energy beyond what it started with and what was done on it since."""
        return self.energy_j - self._start_j - self.work_j

    def fastest_disarmed_mps(self) -> float:
        """The fastest a disarmed drone may move: all the energy it had when it was disarmed
        and the work done on it since, less what it holds now as height, rotation and in its
        springs (plus what they may give back)."""
        assert self.disarmed_from is not None
        energy_j, work_j = self.disarmed_from
        kinetic_j = energy_j + (self.work_j - work_j) - (self.energy_j - self.kinetic_j)
        kinetic_j += self.pressed_j + ENERGY_TOLERANCE_J
        return math.sqrt(max(2.0 * kinetic_j / self.mass_kg, 0.0))


def _springs_j(height_m: float, roll_rad: float, pitch_rad: float) -> float:
    """The energy held in the ground contacts' springs, pressed in by the ground."""
    sr, cr, sp, cp = (
        math.sin(roll_rad),
        math.cos(roll_rad),
        math.sin(pitch_rad),
        math.cos(pitch_rad),
    )
    if height_m > CONTACTS_REACH_M:
        return 0.0
    held_j = 0.0
    for (fwd, right, down), spring_n_per_m in CONTACTS:
        depth_m = -height_m + (-sp * fwd + sr * cp * right + cr * cp * down)
        if depth_m > 0.0:
            held_j += 0.5 * spring_n_per_m * depth_m * depth_m
    return held_j


def fly(scenario: Scenario, base: WorldConfig, params: CopterParams, findings: Findings) -> None:
    """Fly one scenario, checking every step; what breaks a property goes into ``findings``."""
    world = World(
        scenario.world_config(base),
        params,
        seed=scenario.index,
        airborne_alt_m=scenario.alt_m,
    )
    energies = [_Energy(v) for v in world.vehicles]
    actor, other = world.vehicles[scenario.which], world.vehicles[1 - scenario.which]
    script = _Script(scenario, world, actor, other)
    next_target_s = 0.0
    steps = round(scenario.duration_s / world.dt_s)
    label = f"scenario {scenario.index} ({scenario.kind})"
    for _ in range(steps):
        if world.time_s >= next_target_s - 1e-9:
            next_target_s += TARGET_EVERY_S
            script()
        world.step()
        findings.steps += 1
        payload = world.payload
        if payload is not None and not math.isfinite(
            sum(payload.pos_ned_m) + sum(payload.vel_ned_mps)
        ):
            findings.non_finite.append(f"{label}: the object, at t = {world.time_s:.3f} s")
            break
        if not all(
            _check(vehicle, energy, label, i, world.time_s, findings)
            for i, (vehicle, energy) in enumerate(zip(world.vehicles, energies, strict=True))
        ):
            break
    findings.scenarios += 1


def _check(
    vehicle: Vehicle, energy: _Energy, label: str, index: int, time_s: float, findings: Findings
) -> bool:
    """Drone ``index`` after the step that ended at ``time_s``: False once a property is
    broken (in ``findings``)."""
    energy.read(vehicle.airframe.fdm.get_delta_t())

    def where() -> str:
        return f"{label}: drone {index + 1} at t = {time_s:.3f} s"

    if not energy.finite:
        findings.non_finite.append(where())
        return False
    if vehicle.autopilot.armed:  # thrust: only the finite state is checked
        energy.disarmed_from = None
        return True
    if energy.disarmed_from is None:
        energy.disarmed_from = (energy.energy_j, energy.work_j)
        energy.lowest_excess_j = energy.excess_j
    gain_j = energy.excess_j - energy.lowest_excess_j - energy.pressed_j
    findings.max_energy_gain_j = max(findings.max_energy_gain_j, gain_j)
    if gain_j > ENERGY_TOLERANCE_J:
        findings.energy_gains.append(f"{where()}: disarmed, {gain_j:.3f} J gained without work")
        return False
    if energy.settled:  # a contact in motion holds more or less than its springs' estimate
        energy.lowest_excess_j = min(energy.lowest_excess_j, energy.excess_j)
    if energy.speed_mps > findings.max_disarmed_speed_mps:
        findings.max_disarmed_speed_mps = energy.speed_mps
        findings.max_disarmed_speed_at = where()
    if energy.speed_mps > energy.fastest_disarmed_mps():
        findings.too_fast.append(
            f"{where()}: disarmed at {energy.speed_mps:.2f} m/s, faster than it could fall"
        )
        return False
    return True


class _Script:
    """What the autopilots are told, called every TARGET_EVERY_S of simulated time: from the
    scenario's event on, its kind's step."""

    def __init__(self, scenario: Scenario, world: World, actor: Vehicle, other: Vehicle) -> None:
        self.scenario, self.world, self.actor, self.other = scenario, world, actor, other
        speed, bearing = scenario.speed_mps, scenario.bearing_rad
        self.away = (speed * math.cos(bearing), speed * math.sin(bearing), 0.0)
        self.done: set[str] = set()
        kind = scenario.kind
        self.step = _STEPS["land" if kind.startswith("land") else kind]

    def __call__(self) -> None:
        if self.world.time_s >= self.scenario.event_s:
            self.step(self)

    def _velocity(self, vehicle: Vehicle, vel_ned_mps: tuple[float, float, float]) -> None:
        if vehicle.autopilot.mode == Mode.GUIDED and vehicle.autopilot.armed:
            vehicle.autopilot.set_velocity_target(vel_ned_mps)

    def _once(self, name: str, action: Callable[[], object]) -> None:
        if name not in self.done:
            self.done.add(name)
            action()

    def _release(self) -> None:
        away, speed = self.away, self.scenario.speed_mps
        self._velocity(self.actor, (away[0] * 0.3, away[1] * 0.3, -speed))

    def _drop(self) -> None:
        self._once("disarm", lambda: self.actor.autopilot.disarm(force=True))

    def _land(self) -> None:
        self._once("land", lambda: self.actor.autopilot.set_mode(Mode.LAND))
        if self.scenario.kind == "land and climb":
            self._velocity(self.other, (0.0, 0.0, -self.scenario.speed_mps))
        elif self.scenario.kind == "land and fly away":
            self._velocity(self.other, self.away)

    def _dragged(self) -> None:
        self._once("disarm", lambda: self.actor.autopilot.disarm(force=True))
        if self.world.time_s >= self.scenario.event_s + 1.0:
            self._velocity(self.other, (self.away[0], self.away[1], -0.3))

    def _touch_down(self) -> None:
        scenario = self.scenario
        down_s = scenario.event_s + scenario.alt_m / scenario.speed_mps + 0.5  # landed by then
        for vehicle in (self.actor, self.other):
            self._velocity(vehicle, (0.0, 0.0, scenario.speed_mps))
            if self.world.time_s >= down_s:
                vehicle.autopilot.disarm(force=True)


_STEPS: dict[str, Callable[[_Script], None]] = {
    "release": _Script._release,
    "drop": _Script._drop,
    "land": _Script._land,
    "dragged": _Script._dragged,
    "touch-down": _Script._touch_down,
}


def run(
    count: int,
    seed: int,
    base: WorldConfig,
    params: CopterParams,
    first: int = 0,
    progress: Callable[[Findings], None] = lambda findings: None,
) -> Findings:
    """Fly scenarios ``first`` .. ``first + count - 1`` of ``seed``; ``progress`` is told the
    findings so far after each."""
    findings = Findings()
    for index in range(first, first + count):
        fly(Scenario.draw(seed, index), base, params, findings)
        progress(findings)
    return findings
