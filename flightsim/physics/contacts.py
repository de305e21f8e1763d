"""The touch sensor: contact events between the drones, the object and the ground."""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightsim.config.world_config import ContactsConfig

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Event:
    """Something the world reports once, when it starts: a contact, a lift-off, a drop."""

    time_s: float
    kind: str  # "drone_ground", "drone_collision", "payload_touch", "payload_lifted", ...
    vehicle: int | None  # 0-based vehicle index, None for the pair or the object
    detail: str = ""


class TouchSensor:
    """Reports each contact as it begins; ``active`` lists the contacts present now."""

    def __init__(self, config: ContactsConfig, gear_height_m: float, vehicles: int) -> None:
        self.config = config
        self.gear_height_m = gear_height_m
        self.airborne = [False] * vehicles
        self.active: frozenset[str] = frozenset()

    def check(self, time_s: float, drones_ned_m: list[Vec3], payload_ned_m: Vec3) -> list[Event]:
        c = self.config
        now: dict[str, tuple[str, int | None]] = {}
        for i, (_, _, d) in enumerate(drones_ned_m):
            height = -d - self.gear_height_m
            if height > c.airborne_height_m:
                self.airborne[i] = True
            elif self.airborne[i] and height <= 0.02:
                now[f"drone{i + 1}_ground"] = ("drone_ground", i)
        for i in range(len(drones_ned_m)):
            for j in range(i + 1, len(drones_ned_m)):
                if math.dist(drones_ned_m[i], drones_ned_m[j]) < c.collision_radius_m:
                    now[f"drone{i + 1}_drone{j + 1}"] = ("drone_collision", None)
        for i, drone in enumerate(drones_ned_m):
            if math.dist(drone, payload_ned_m) < c.payload_touch_radius_m:
                now[f"payload_drone{i + 1}"] = ("payload_touch", i)
        if not now and not self.active:
            return []
        events = [
            Event(time_s, kind, vehicle, name)
            for name, (kind, vehicle) in sorted(now.items())
            if name not in self.active
        ]
        self.active = frozenset(now)
        return events
