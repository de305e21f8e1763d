"""ArduPilot-autotest-style waits: each runs the world on simulated time and raises on timeout."""

from __future__ import annotations

import math

from flightsim.world.scripted_flights import run_until
from flightsim.world.world import World


def height_m(world: World, vehicle: int) -> float:
    return -world.states[vehicle].pos_ned_m[2]


def wait_altitude(world: World, vehicle: int, min_m: float, max_m: float, timeout_s: float) -> None:
    run_until(
        world,
        lambda: min_m <= height_m(world, vehicle) <= max_m,
        timeout_s,
        f"vehicle {vehicle + 1} altitude within {min_m:g}..{max_m:g} m",
    )


def wait_disarmed(world: World, vehicle: int, timeout_s: float) -> None:
    run_until(
        world,
        lambda: not world.vehicles[vehicle].autopilot.armed,
        timeout_s,
        f"vehicle {vehicle + 1} to disarm",
    )


def wait_groundspeed(
    world: World, vehicle: int, min_mps: float, max_mps: float, timeout_s: float
) -> None:
    def speed() -> float:
        vn, ve, _ = world.states[vehicle].vel_ned_mps
        return math.hypot(vn, ve)

    run_until(
        world,
        lambda: min_mps <= speed() <= max_mps,
        timeout_s,
        f"vehicle {vehicle + 1} ground speed within {min_mps:g}..{max_mps:g} m/s",
    )


def wait_event(world: World, kind: str, timeout_s: float) -> None:
    run_until(world, lambda: any(e.kind == kind for e in world.events), timeout_s, f"event {kind}")
