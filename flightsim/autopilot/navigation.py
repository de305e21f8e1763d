"""Where RTL and AUTO take the vehicle: a leg at a time, as ArduCopter's mode_rtl and
mode_auto sequence them.

A ``Leg`` is a position to fly to at a speed, or a landing; the autopilot flies it. Positions
are in the vehicle's local NED frame (metres), whose origin is home on the ground.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.config.copter_params import CopterParams

Vec3 = tuple[float, float, float]
HOME_NED_M: Vec3 = (0.0, 0.0, 0.0)
ALT_REACHED_M = 0.3  # a climb or descent this close to its altitude is done


class Leg(NamedTuple):
    """Fly to ``pos_ned_m`` at ``speed_mps`` (None: WPNAV_SPEED), or land (``pos_ned_m``
    None): down onto ``land_ne_m``, or (None) straight down from where the landing began."""

    pos_ned_m: Vec3 | None
    speed_mps: float | None = None
    land_ne_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class NavItem:
    """One mission item, its place resolved into the local frame (None: where the vehicle is
    when the item starts; a None altitude keeps the current one)."""

    command: int
    ne_m: tuple[float, float] | None
    alt_m: float | None  # above home
    hold_s: float = 0.0
    speed: tuple[int, float] | None = None  # DO_CHANGE_SPEED's speed type and speed (m/s)


NAV_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    }
)
MISSION_COMMANDS = NAV_COMMANDS | {mavlink.MAV_CMD_DO_CHANGE_SPEED}


def _horizontal_m(a: Vec3, ne: tuple[float, float]) -> float:
    return math.hypot(a[0] - ne[0], a[1] - ne[1])


class Rtl:
    """Climb to RTL_ALT (at least RTL_CLIMB_MIN higher), return above home, loiter
    RTL_LOIT_TIME, then land, or hover at RTL_ALT_FINAL."""

    def __init__(self, params: CopterParams, pos_ned_m: Vec3) -> None:
        self.params = params
        alt_m = -pos_ned_m[2] + params.RTL_CLIMB_MIN / 100.0
        if params.RTL_ALT > 0:
            alt_m = max(alt_m, params.RTL_ALT / 100.0)
        self.return_d_m = -alt_m
        self.start_ne_m = (pos_ned_m[0], pos_ned_m[1])
        self.stage = "climb"
        self._loiter_since_s: float | None = None

    def leg(self, time_s: float, pos_ned_m: Vec3) -> Leg:
        p = self.params
        speed = p.RTL_SPEED / 100.0 if p.RTL_SPEED > 0 else None
        if self.stage == "climb":
            if abs(pos_ned_m[2] - self.return_d_m) > ALT_REACHED_M:
                return Leg((*self.start_ne_m, self.return_d_m))
            self.stage = "return"
        home = (HOME_NED_M[0], HOME_NED_M[1], self.return_d_m)
        if self.stage == "return":
            if _horizontal_m(pos_ned_m, home[:2]) > p.WPNAV_RADIUS / 100.0:
                return Leg(home, speed)
            self.stage, self._loiter_since_s = "loiter", time_s
        if self.stage == "loiter":
            if time_s - self._loiter_since_s < p.RTL_LOIT_TIME / 1000.0:
                return Leg(home)
            self.stage = "final"
        if p.RTL_ALT_FINAL > 0:
            return Leg((home[0], home[1], -p.RTL_ALT_FINAL / 100.0))
        return Leg(None, land_ne_m=home[:2])


class AutoMission:
    """The mission AUTO flies: items by sequence number (0 is home, never flown), the current
    one, and the ones reached since last asked. As in ArduPilot's AP_Mission, the DO items
    after a NAV item run as that NAV item starts, and a finished mission starts again from
    item 1. ``set_speed`` carries out DO_CHANGE_SPEED (speed type, m/s)."""

    def __init__(self, params: CopterParams, set_speed: Callable[[int, float], object]) -> None:
        self.params = params
        self.set_speed = set_speed
        self.items: list[NavItem] = []
        self.current = 0
        self.reached: list[int] = []  # for MISSION_ITEM_REACHED
        self.finished = False
        self.started = False  # flown in AUTO since it was loaded
        self._item_started = False
        self._hold_since_s: float | None = None
        self._start_ne_m: tuple[float, float] = (0.0, 0.0)
        self._start_d_m = 0.0
        self._rtl: Rtl | None = None
        self.speed_mps: float | None = None  # horizontal, from DO_CHANGE_SPEED

    def load(self, items: list[NavItem]) -> None:
        """A new mission, from item 1."""
        self.items = items
        self.started = False
        self.speed_mps = None
        self.set_current(1 if len(items) > 1 else 0)

    def set_current(self, seq: int) -> None:
        self.current = seq
        self.finished = False
        self._item_started = False

    def resume(self) -> None:
        """AUTO entered: from the current item, or from item 1 if the mission was done."""
        self.set_current(1 if self.finished else self.current)
        self.speed_mps = None

    def has_items(self) -> bool:
        return len(self.items) > 1

    @property
    def taking_off(self) -> bool:
        return (
            not self.finished
            and self._item_started
            and self.items[self.current].command == mavlink.MAV_CMD_NAV_TAKEOFF
        )

    def first_nav(self) -> NavItem | None:
        """The NAV item AUTO would fly first (a finished mission starts again at 1)."""
        start = 1 if self.finished else max(self.current, 1)
        return next((i for i in self.items[start:] if i.command in NAV_COMMANDS), None)

    def leg(self, time_s: float, pos_ned_m: Vec3, landed: bool) -> Leg | None:
        """The leg of the current item (advancing past finished ones); None when the mission
        is done: hold where it ends."""
        if self.current == 0:
            self.set_current(1)
        self.started = True
        while not self.finished:
            if self.current >= len(self.items):
                self._finish()
                return None
            item = self.items[self.current]
            if not self._item_started:
                self._start(item, pos_ned_m)
            leg = self._leg_of(item, time_s, pos_ned_m, landed)
            if leg is not None:
                return leg
            if item.command in NAV_COMMANDS:
                self.reached.append(self.current)
            self.set_current(self.current + 1)
        return None

    def landed(self) -> None:
        """The vehicle touched down on the current item's landing: it is reached, and the
        mission over."""
        if not self.finished:
            self.reached.append(self.current)
            self._finish()

    def _finish(self) -> None:
        self.current = max(len(self.items) - 1, 0)  # MISSION_CURRENT stays in range
        self.finished = True

    def _start(self, item: NavItem, pos_ned_m: Vec3) -> None:
        self._item_started = True
        self._hold_since_s = None
        self._start_ne_m = (pos_ned_m[0], pos_ned_m[1])
        self._start_d_m = pos_ned_m[2]
        is_rtl = item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
        self._rtl = Rtl(self.params, pos_ned_m) if is_rtl else None
        if item.speed is not None:
            self.set_speed(*item.speed)
        if item.command in NAV_COMMANDS:  # its DO items run as it starts
            for following in self.items[self.current + 1 :]:
                if following.command in NAV_COMMANDS:
                    break
                if following.speed is not None:
                    self.set_speed(*following.speed)

    def _target(self, item: NavItem) -> Vec3:
        ne = item.ne_m if item.ne_m is not None else self._start_ne_m
        d = -item.alt_m if item.alt_m is not None else self._start_d_m
        return ne[0], ne[1], d

    def _leg_of(self, item: NavItem, time_s: float, pos: Vec3, landed: bool) -> Leg | None:
        """The item's leg, or None once it is done."""
        cmd = item.command
        if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            return None
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            target = (*self._start_ne_m, min(self._start_d_m, self._target(item)[2]))
            return None if pos[2] <= target[2] + ALT_REACHED_M else Leg(target)
        if cmd == mavlink.MAV_CMD_NAV_WAYPOINT:
            target = self._target(item)
            if self._hold_since_s is None:
                if math.dist(pos, target) > self.params.WPNAV_RADIUS / 100.0:
                    return Leg(target, self.speed_mps)
                self._hold_since_s = time_s
            return Leg(target) if time_s - self._hold_since_s < item.hold_s else None
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            if landed:
                return None
            if item.ne_m is not None and self._hold_since_s is None:
                above = (*item.ne_m, self._start_d_m)
                if _horizontal_m(pos, item.ne_m) > self.params.WPNAV_RADIUS / 100.0:
                    return Leg(above, self.speed_mps)
                self._hold_since_s = time_s
            return Leg(None, land_ne_m=item.ne_m)
        # MAV_CMD_NAV_RETURN_TO_LAUNCH
        leg = self._rtl.leg(time_s, pos)
        return None if landed and leg.pos_ned_m is None else leg
