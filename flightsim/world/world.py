"""The world: two F450s side by side, the object on its tethers, sensors and autopilots,
stepped together at the physics rate.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from flightsim.autopilot.autopilot import Autopilot
from flightsim.config.copter_params import CopterParams
from flightsim.config.sim_params import NAMES as SIM_NAMES
from flightsim.config.sim_params import SimParams
from flightsim.config.world_config import WorldConfig, check_divides
from flightsim.physics.airframe import Airframe, AirframeState
from flightsim.physics.battery import BATTERY_RATE_HZ, Battery
from flightsim.physics.contacts import Event, TouchSensor
from flightsim.physics.payload import Payload
from flightsim.physics.sensors import Ahrs, AttitudeSample, Gps, GpsSample, Imu, ImuSample
from flightsim.world.clock import Clock
from flightsim.world.truth_log import TruthLog
from flightsim.world.turbulence import GUST_RATE_HZ, Turbulence
from mav_common.errors import UserError
from mav_common.geo import GeoOrigin
from mav_common.protocol import GPS_FIX_3D, GPS_FIX_NONE

Vec3 = tuple[float, float, float]
STILL_AIR: Vec3 = (0.0, 0.0, 0.0)
BATTERY_STREAM = 0xBA77  # the packs' random streams, apart from the sensors'
TURBULENCE_STREAM = 0x7AB  # the gusts' random stream


class BrokenStateError(UserError):
    """A vehicle's simulated state is no longer finite: the world cannot go on."""


def finite(state: AirframeState) -> bool:
    """Every field of ``state`` is finite (their sum is not, when one is not)."""
    pos, vel, roll, pitch, yaw, rates, force = state
    return math.isfinite(sum(pos) + sum(vel) + roll + pitch + yaw + sum(rates) + sum(force))


class Vehicle:
    """One drone: airframe, sensors and autopilot, in its own local frame (origin at start)."""

    def __init__(
        self,
        index: int,
        world: WorldConfig,
        params: CopterParams,
        offset_ne_m: tuple[float, float],
        heading_rad: float,
        rng: np.random.Generator,
        start_height_m: float,
        battery_rng: np.random.Generator,
    ) -> None:
        home = world.home
        self.index = index
        self.offset_ned_m: Vec3 = (offset_ne_m[0], offset_ne_m[1], 0.0)
        world_origin = GeoOrigin(home.lat_deg, home.lon_deg, home.alt_m)
        lat, lon, alt = world_origin.to_geodetic(offset_ne_m[0], offset_ne_m[1], 0.0)
        self.origin = GeoOrigin(lat, lon, alt)
        self.airframe = Airframe(
            world.airframe.model,
            self.origin,
            heading_rad,
            1.0 / world.physics.rate_hz,
            world.airframe.attach_below_cg_m,
            start_height_m,
        )
        self.params = params
        self.airframe.set_gains(params)
        self.sim = SimParams(SIM_BATT_CAP_AH=world.battery.capacity_mah / 1000.0)
        self._wind = world.wind
        self.wind_ne_mps = world.wind.velocity_ne_mps  # the steady wind
        self.turbulence_w20_mps = world.wind.turbulence_w20_mps
        self.calm = world.wind.calm
        if not self.calm:
            self._set_wind()
        self.autopilot = Autopilot(params)
        self.battery = Battery(world.battery, battery_rng)
        self.gps = Gps(world.gps, self.origin, rng)
        self.imu = Imu(world.imu, rng)
        self.ahrs = Ahrs(world.ahrs, rng)
        self.gps_sample = GpsSample(0.0, GPS_FIX_NONE, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), 0, 99.99)
        self.imu_sample: ImuSample | None = None
        self.attitude: AttitudeSample | None = None

    def param_names(self) -> list[str]:
        """The autopilot's parameters, then the simulation's (the PARAM protocol's order)."""
        return [*self.params.names(), *self.sim.names()]

    def get_param(self, name: str) -> float:
        return float(getattr(self.sim if name in SIM_NAMES else self.params, name))

    def set_param(self, name: str, value: float) -> None:
        """Set one autopilot or SIM_ parameter while running, as PARAM_SET does (through
        ``World.set_param``, which knows whether the air is still calm)."""
        value = float(value)
        if name not in SIM_NAMES:
            setattr(self.params, name, value)
            self.autopilot.reload_params()
            self.airframe.set_gains(self.params)
            return
        sim = self.sim
        setattr(sim, name, value)
        if name.startswith("SIM_GPS1_"):
            self.gps.enabled = sim.SIM_GPS1_ENABLE != 0.0
            self.gps.glitch = sim.gps_glitch
        elif name.startswith("SIM_ENGINE_"):
            self.airframe.set_motor_multipliers(sim.motor_multipliers())
        elif name == "SIM_TETHER_CUT":
            return  # the world's object (World.set_param)
        elif name == "SIM_BATT_VOLTAGE":
            self.battery.set_resting_voltage(value)
        elif name == "SIM_BATT_CAP_AH":
            self.battery.capacity_mah = value * 1000.0
        else:
            self._set_wind()

    def _set_wind(self) -> None:
        """world.toml's wind with SIM_WIND_* on top; SIM_WIND_TURB, when set, is the
        turbulence's W20 (the world's gusts, World.step)."""
        wind, sim = self._wind, self.sim
        extra_n, extra_e = sim.wind_ne_mps()
        velocity = (wind.velocity_ne_mps[0] + extra_n, wind.velocity_ne_mps[1] + extra_e)
        w20 = sim.SIM_WIND_TURB if sim.SIM_WIND_TURB > 0.0 else wind.turbulence_w20_mps
        self.wind_ne_mps, self.turbulence_w20_mps = velocity, w20
        self.calm = velocity == (0.0, 0.0) and w20 == 0.0
        self.airframe.set_wind(velocity)
        if w20 == 0.0:
            self.airframe.set_gust(0.0, 0.0, 0.0)

    def to_world(self, local_ned_m: Vec3) -> Vec3:
        o = self.offset_ned_m
        return local_ned_m[0] + o[0], local_ned_m[1] + o[1], local_ned_m[2] + o[2]


def _due_at(k: int, *every: int) -> tuple[bool, ...] | None:
    """Which of the periodic tasks, each run every ``every[i]`` physics steps, fall on step
    ``k``; None when none does."""
    due = tuple(k % n == 0 for n in every)
    return due if any(due) else None


class World:
    """The simulated world, advanced one physics step at a time by ``step``."""

    def __init__(
        self,
        config: WorldConfig,
        params: CopterParams,
        seed: int | None = None,
        vehicles: int = 2,
        heading_deg: float | None = None,
        truth_log: Path | None = None,
        airborne_alt_m: float | None = None,
    ) -> None:
        """``airborne_alt_m`` starts both drones hovering there in GUIDED, the object hanging
        below them: a shortcut past the take-off for training."""
        self.config = config
        rate = config.physics.rate_hz
        check_divides(rate, {"SCHED_LOOP_RATE": params.SCHED_LOOP_RATE})
        check_divides(rate, {"the battery monitor's rate": BATTERY_RATE_HZ})
        self.dt_s = 1.0 / rate
        self._imu_every = rate // config.imu.rate_hz
        self._gps_every = rate // config.gps.rate_hz
        self._ap_every = rate // int(params.SCHED_LOOP_RATE)
        self._ap_dt_s = self._ap_every * self.dt_s
        self._contact_every = rate // config.contacts.rate_hz
        self._battery_every = rate // BATTERY_RATE_HZ
        self._battery_dt_s = self._battery_every * self.dt_s
        self._log_every = rate // config.truth_log.rate_hz
        check_divides(rate, {"the gusts' rate": GUST_RATE_HZ})
        self._gust_every = rate // GUST_RATE_HZ
        # What is due at each physics step of a second (every rate divides the physics rate):
        # (IMU, GPS, autopilot, battery, contacts, truth log), or None when nothing is.
        self._due = tuple(
            _due_at(
                k,
                self._imu_every,
                self._gps_every,
                self._ap_every,
                self._battery_every,
                self._contact_every,
                self._log_every,
            )
            for k in range(rate)
        )
        self.seed = config.seed if seed is None else seed
        heading = math.radians(
            config.formation.start_heading_deg if heading_deg is None else heading_deg
        )
        self.heading_rad = heading
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(vehicles)]
        # The packs draw from streams of their own, so the sensors' noise is as without them.
        battery_rngs = [
            np.random.default_rng(s)
            for s in np.random.SeedSequence([self.seed, BATTERY_STREAM]).spawn(vehicles)
        ]
        sep = config.formation.separation_m
        right = (-math.sin(heading), math.cos(heading))
        self.vehicles: list[Vehicle] = []
        gear_m = config.airframe.gear_height_m
        start_height_m = gear_m if airborne_alt_m is None else airborne_alt_m
        for i in range(vehicles):
            # Side by side across the heading, centred on home: vehicle 1 on the left.
            k = (i - (vehicles - 1) / 2.0) * sep
            self.vehicles.append(
                Vehicle(
                    i,
                    config,
                    dataclasses.replace(params),
                    (k * right[0], k * right[1]),
                    heading,
                    rngs[i],
                    start_height_m,
                    battery_rngs[i],
                )
            )
        self.payload: Payload | None = None
        if vehicles == 2:
            hang_m = 0.0
            if airborne_alt_m is not None:
                p = config.payload
                below_m = math.sqrt(max(p.tether_length_m**2 - (sep / 2.0) ** 2, 0.0))
                hang_m = airborne_alt_m - config.airframe.attach_below_cg_m - below_m
            self.payload = Payload(config.payload, (0.0, 0.0, -hang_m))
            self.payload.lifted = airborne_alt_m is not None
        self._runs = [v.airframe.fdm.run for v in self.vehicles]
        self._tether_ends = [(v.airframe, v.offset_ned_m) for v in self.vehicles]
        self._calm = config.wind.calm  # still air around the object (set_param keeps it)
        self.turbulence = Turbulence(
            np.random.default_rng(np.random.SeedSequence([self.seed, TURBULENCE_STREAM]))
        )
        self._turbulent = config.wind.turbulence_w20_mps > 0.0  # on either drone
        self.touch = TouchSensor(config.contacts, config.airframe.gear_height_m, vehicles)
        self.events: list[Event] = []
        self.step_count = 0
        self.time_s = 0.0
        self._states: list[AirframeState] = [v.airframe.state() for v in self.vehicles]
        self._states_fresh = True  # read since the last physics step
        self._truth_log = TruthLog(truth_log, vehicles) if truth_log else None
        self._logged_step = -1  # the step of the truth log's last row
        if airborne_alt_m is not None:
            for v, state in zip(self.vehicles, self._states, strict=True):
                v.autopilot.start_airborne(state)
        self._sample(0)

    @property
    def states(self) -> list[AirframeState]:
        """Each vehicle's truth in its own local frame, as of the last sensor tick."""
        return self._states

    def set_param(self, index: int, name: str, value: float) -> None:
        """Set vehicle ``index``'s parameter ``name`` (autopilot or SIM_) while running;
        SIM_TETHER_CUT cuts that vehicle's tether to the object."""
        self.vehicles[index].set_param(name, value)
        if name == "SIM_TETHER_CUT" and value and self.payload is not None:
            event = self.payload.cut(index)
            if event:
                self._payload_event(event)
        self._calm = all(v.calm for v in self.vehicles)
        self._turbulent = any(v.turbulence_w20_mps > 0.0 for v in self.vehicles)

    def world_position_ned_m(self, index: int) -> Vec3:
        v = self.vehicles[index]
        return v.to_world(v.airframe.position_ned_m())

    def step(self) -> None:
        payload = self.payload
        if payload is not None:
            air = STILL_AIR if self._calm else self._air_at_payload()
            if payload.attached:
                (a1, o1), (a2, o2) = self._tether_ends
                s1, s2 = self._states if self._states_fresh else (None, None)
                ends = (a1.attach_point(o1, s1), a2.attach_point(o2, s2))
                event = payload.step(self.dt_s, ends, air)
                (f1, f2) = payload.force_on_drone_ned_n
                a1.apply_force_ned(f1[0], f1[1], f1[2])
                a2.apply_force_ned(f2[0], f2[1], f2[2])
            else:
                event = payload.step(self.dt_s, None, air)
            if event:
                self._payload_event(event)
        self._states_fresh = False
        if self._turbulent and self.step_count % self._gust_every == 0:
            self._gust()
        for run in self._runs:
            run()
        self.step_count += 1
        self.time_s = self.step_count * self.dt_s
        self._sample(self.step_count)

    def _gust(self) -> None:
        """The gusts of the next 1 / GUST_RATE_HZ, from the pair's mean height and airspeed
        (as of the last sensor tick) in the steady wind of drone 1."""
        height_m = an = ae = ad = 0.0
        for state in self._states:
            pos, vel = state.pos_ned_m, state.vel_ned_mps
            height_m -= pos[2]
            an += vel[0]
            ae += vel[1]
            ad += vel[2]
        count = len(self._states)
        wn, we = self.vehicles[0].wind_ne_mps
        an, ae, ad = an / count - wn, ae / count - we, ad / count
        turbulence = self.turbulence
        turbulence.step(
            self._gust_every * self.dt_s, height_m / count, math.sqrt(an * an + ae * ae + ad * ad)
        )
        for v in self.vehicles:
            if v.turbulence_w20_mps > 0.0:
                gn, ge, gd = turbulence.gust_ned_mps(v.turbulence_w20_mps, v.wind_ne_mps)
                v.airframe.set_gust(gn, ge, gd)

    def _air_at_payload(self) -> tuple[float, float, float]:
        """The air the object moves through in wind: the mean of what both drones meet."""
        (n1, e1, d1), (n2, e2, d2) = (v.airframe.air_velocity_ned_mps() for v in self.vehicles)
        return (n1 + n2) / 2.0, (e1 + e2) / 2.0, (d1 + d2) / 2.0

    def _payload_event(self, event: str) -> None:
        kind, _, detail = event.partition(": ")
        self.events.append(Event(self.time_s, f"payload_{kind}", None, detail))

    def _sample(self, k: int) -> None:
        due = self._due[k % len(self._due)]
        if due is None:
            return
        imu, gps, ap, battery, contacts, log = due
        t = self.time_s
        if imu or gps or ap:
            self._states = states = [v.airframe.state() for v in self.vehicles]
            self._states_fresh = True
            for v, state in zip(self.vehicles, states, strict=True):
                if not finite(state):
                    raise BrokenStateError(
                        f"vehicle {v.index + 1}'s state is no longer finite at "
                        f"t = {t:.3f} s (sim): the world cannot go on"
                    )
            ap_dt_s = self._ap_dt_s
            for v, state in zip(self.vehicles, states, strict=True):
                if imu:
                    v.imu_sample = v.imu.sample(t, state)
                if gps:
                    v.gps_sample = fix = v.gps.sample(t, state)
                    if fix.fix_type >= GPS_FIX_3D:
                        n, e, _ = v.origin.to_ned(fix.lat_deg, fix.lon_deg, fix.alt_m)
                        v.autopilot.fuse_gps(t, (n - state.pos_ned_m[0], e - state.pos_ned_m[1]))
                if ap:
                    v.attitude = attitude = v.ahrs.sample(t, state)
                    armed, throttle, rates, reset = v.autopilot.update(
                        t, ap_dt_s, state, attitude, v.gps_sample.fix_type, v.battery
                    )
                    v.airframe.command(armed, throttle, rates, reset)
        if battery:
            for v in self.vehicles:
                pilot = v.autopilot
                v.battery.step(
                    self._battery_dt_s, pilot.armed, pilot.throttle, v.params.MOT_THST_HOVER
                )
        if contacts:
            drones = [self.world_position_ned_m(i) for i in range(len(self.vehicles))]
            payload_pos = tuple(self.payload.pos_ned_m) if self.payload else (math.inf,) * 3
            self.events += self.touch.check(t, drones, payload_pos)
        if log and self._truth_log is not None:
            self._truth_log.write(self._truth_row())
            self._logged_step = k

    def _truth_row(self) -> list[float | int | str]:
        row: list[float | int | str] = [self.time_s]
        for v in self.vehicles:
            s = v.airframe.state()
            row += [*v.to_world(s.pos_ned_m), *s.vel_ned_mps]
            row += [s.roll_rad, s.pitch_rad, s.yaw_rad, int(v.autopilot.armed or v.airframe.driven)]
        p = self.payload
        if p is not None:
            row += [*p.pos_ned_m, *p.vel_ned_mps, *p.tension_n]
            row += [";".join(sorted(self.touch.active)), p.state]
        else:
            row += [""] * 8 + [";".join(sorted(self.touch.active)), ""]
        return row

    def run(self, seconds: float, clock: Clock | None = None) -> None:
        """Advance ``seconds`` of simulated time, paced by ``clock`` (lockstep by default)."""
        end = self.step_count + round(seconds / self.dt_s)
        while self.step_count < end:
            self.step()
            if clock is not None:
                clock.wait(self.time_s)

    def close(self) -> None:
        """Ends the truth log with the state the world stopped in, then closes it."""
        if self._truth_log is not None:
            if self._logged_step != self.step_count:  # between rows, or stopped by a broken state
                self._truth_log.write(self._truth_row())
            self._truth_log.close()
            self._truth_log = None
