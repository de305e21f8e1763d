"""Scripted flights of the pair through the autopilot's own API: take-off, velocity legs, land.

Used by ``flightsim demo`` and ``flightsim bench``; companion computers use MAVLink instead.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from flightsim.world.clock import Clock
from flightsim.world.world import World
from mav_common.errors import UserError
from mav_common.protocol import Mode

COMMAND_PERIOD_S = 0.5  # velocity targets are re-sent at 2 Hz, well inside GUID_TIMEOUT


class FlightError(UserError):
    """The scripted flight could not go on: a command was refused or a wait timed out."""


@dataclass(frozen=True)
class Leg:
    """Fly ``vel_ned_mps`` with ``yaw_rate_rps`` for ``duration_s``."""

    vel_ned_mps: tuple[float, float, float]
    yaw_rate_rps: float
    duration_s: float


# A box with a turn on the way: 2 m/s legs, the last one yawing, then a stop.
BOX = (
    Leg((2.0, 0.0, 0.0), 0.0, 6.0),
    Leg((0.0, 2.0, 0.0), 0.0, 6.0),
    Leg((-2.0, 0.0, 0.0), 0.0, 6.0),
    Leg((0.0, -2.0, 0.0), 0.2, 6.0),
    Leg((0.0, 0.0, 0.0), -0.2, 6.0),
)


def _accept(reason: str | None, what: str) -> None:
    if reason is not None:
        raise FlightError(f"{what} refused: {reason}")


def run_until(
    world: World,
    done: Callable[[], bool],
    timeout_s: float,
    what: str,
    clock: Clock | None = None,
) -> None:
    """Step until ``done()`` holds; raise FlightError after ``timeout_s`` of simulated time."""
    deadline = world.time_s + timeout_s
    while not done():
        if world.time_s >= deadline:
            raise FlightError(f"timed out after {timeout_s:g} s (sim) waiting for {what}")
        world.run(0.1, clock)


def take_off(world: World, alt_m: float, clock: Clock | None = None) -> None:
    """Wait for every autopilot's position estimate (EKF3's origin, a few seconds after the
    GPS fix), then GUIDED, arm and take off every vehicle together."""
    run_until(
        world,
        lambda: all(v.autopilot.ekf_gps.origin_set for v in world.vehicles),
        30.0,
        "a position estimate",
    )
    for v in world.vehicles:
        _accept(v.autopilot.set_mode(Mode.GUIDED), "GUIDED")
        _accept(v.autopilot.arm(), "arming")
        _accept(v.autopilot.takeoff(alt_m), "take-off")
    run_until(
        world,
        lambda: all(-s.pos_ned_m[2] > alt_m - 0.2 for s in world.states),
        60.0,
        f"take-off to {alt_m:g} m",
        clock,
    )


def fly_legs(world: World, legs: tuple[Leg, ...], clock: Clock | None = None) -> None:
    for leg in legs:
        end = world.time_s + leg.duration_s
        while world.time_s < end - 1e-9:
            for v in world.vehicles:
                _accept(
                    v.autopilot.set_velocity_target(leg.vel_ned_mps, leg.yaw_rate_rps), "velocity"
                )
            world.run(min(COMMAND_PERIOD_S, end - world.time_s), clock)


def land(world: World, clock: Clock | None = None) -> None:
    for v in world.vehicles:
        _accept(v.autopilot.set_mode(Mode.LAND), "LAND")
    run_until(
        world, lambda: not any(v.autopilot.armed for v in world.vehicles), 120.0, "disarm", clock
    )
