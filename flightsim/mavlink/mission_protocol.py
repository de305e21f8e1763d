"""The MAVLink mission protocol of one vehicle, as ArduPilot's MissionItemProtocol runs it.

Upload: MISSION_COUNT, then the vehicle asks for each item with MISSION_REQUEST (as ArduPilot
does, whatever the ground station sent) and takes MISSION_ITEM_INT or MISSION_ITEM; an
unanswered request is sent again every second, and 8 s without an item cancels the upload
(MAV_MISSION_OPERATION_CANCELLED), keeping the mission as it was. An item out of sequence is
answered MAV_MISSION_INVALID_SEQUENCE and the upload goes on; an item the vehicle cannot fly
(command, frame, a NaN parameter) ends it with the matching MISSION_ACK. Download:
MISSION_REQUEST_LIST, MISSION_COUNT, then MISSION_REQUEST_INT or MISSION_REQUEST, answered in
kind. Item 0 is always home. Timeouts run on simulated time. Only the mission itself is
served: fence and rally transfers are answered MAV_MISSION_UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot.navigation import MISSION_COMMANDS, NAV_COMMANDS, NavItem
from mav_common.geo import GeoOrigin

RESEND_S = 1.0  # an unanswered MISSION_REQUEST goes again after this
UPLOAD_TIMEOUT_S = 8.0  # no item for this long cancels the upload
MISSION = mavlink.MAV_MISSION_TYPE_MISSION
RELATIVE_FRAMES = (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
ABSOLUTE_FRAMES = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)
ITEM_FRAMES = (*RELATIVE_FRAMES, *ABSOLUTE_FRAMES, mavlink.MAV_FRAME_MISSION)
# Commands whose param4 (yaw) may be NaN; every other parameter must be a number.
_NAN_YAW = (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_TAKEOFF)
_INVALID_PARAM = (
    mavlink.MAV_MISSION_INVALID_PARAM1,
    mavlink.MAV_MISSION_INVALID_PARAM2,
    mavlink.MAV_MISSION_INVALID_PARAM3,
    mavlink.MAV_MISSION_INVALID_PARAM4,
)


@dataclass(frozen=True)
class Item:
    """One stored mission item, in MISSION_ITEM_INT's units (lat/lon in 1e-7 degrees)."""

    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    autocontinue: int = 1


def item_of(msg: mavlink.MAVLink_message) -> Item:
    """A MISSION_ITEM_INT, or a MISSION_ITEM (degrees) in MISSION_ITEM_INT's units; a
    latitude or longitude that is no number, or far off the globe, becomes one that
    ``check_item`` refuses."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        x, y = (round(v * 1e7) if math.isfinite(v) and abs(v) <= 360 else OFF_GLOBE for v in (x, y))
    params = (msg.param1, msg.param2, msg.param3, msg.param4)
    return Item(msg.frame, msg.command, params, int(x), int(y), msg.z, msg.autocontinue)


OFF_GLOBE = 2**31 - 1  # INT32_MAX: "no position" in MAVLink's int fields, and never valid


def on_globe(lat_e7: int, lon_e7: int) -> bool:
    return abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000


def local_ne_m(origin: GeoOrigin, lat_e7: int, lon_e7: int) -> tuple[float, float]:
    """A latitude and longitude (1e-7 degrees) as metres north and east of ``origin``."""
    n, e, _ = origin.to_ned(lat_e7 / 1e7, lon_e7 / 1e7, origin.alt_m)
    return n, e


def altitude_above_home_m(frame: int, z: float, origin: GeoOrigin) -> float | None:
    """An item's altitude above home, from a relative or an AMSL frame (None: neither)."""
    if frame in RELATIVE_FRAMES:
        return z
    if frame in ABSOLUTE_FRAMES:
        return z - origin.alt_m
    return None


def nav_item(item: Item, origin: GeoOrigin) -> NavItem:
    """What AUTO flies for a stored item: its place in the local frame. As ArduCopter reads
    an item, lat = lon = 0 means "where the vehicle is" and an altitude of 0 "the current
    altitude"; NAV_WAYPOINT's param1 holds whole seconds (ArduCopter keeps an integer), and
    its acceptance radius is WPNAV_RADIUS."""
    ne = local_ne_m(origin, item.x, item.y) if item.x or item.y else None
    alt = altitude_above_home_m(item.frame, item.z, origin) if item.z != 0 else None
    if item.command == mavlink.MAV_CMD_NAV_LAND:
        alt = None
    hold = float(int(item.params[0])) if item.command == mavlink.MAV_CMD_NAV_WAYPOINT else 0.0
    speed = None
    if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        speed = (int(item.params[0]), item.params[1])
    return NavItem(item.command, ne, alt, hold_s=hold, speed=speed)


def check_item(item: Item) -> int | None:
    """The MISSION_ACK result refusing ``item``, or None when the vehicle can fly it."""
    if item.command not in MISSION_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.frame not in ITEM_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    for k, value in enumerate(item.params):
        if not math.isfinite(value) and not (k == 3 and item.command in _NAN_YAW):
            return _INVALID_PARAM[k]
    if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and item.params[0] not in (0, 1, 2, 3):
        return mavlink.MAV_MISSION_INVALID_PARAM1
    if abs(item.x) > 900_000_000:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if abs(item.y) > 1_800_000_000:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if item.command in NAV_COMMANDS and not math.isfinite(item.z):  # a DO_ item has no z
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return None


class MissionProtocol:
    """One vehicle's side of the mission protocol. ``on_mission`` hears of each mission that
    arrives whole (or is cleared), as NavItems; ``home`` gives item 0. A mission AUTO is
    flying is not cleared (MAV_MISSION_ERROR), as ArduPilot's AP_Mission refuses."""

    def __init__(
        self,
        mav: mavlink.MAVLink,
        origin: GeoOrigin,
        on_mission: Callable[[list[NavItem]], None],
        home: Callable[[], Item],
        flying_mission: Callable[[], bool],
    ) -> None:
        self.mav = mav
        self.origin = origin
        self.on_mission = on_mission
        self.home = home
        self.flying_mission = flying_mission  # true while AUTO flies it: it cannot be cleared
        self.items: list[Item] = []  # 1 .. n; item 0 is home
        self.texts: list[tuple[int, str]] = []  # STATUSTEXT to send
        self._upload: list[Item] | None = None
        self._count = 0
        self._peer = (0, 0)
        self._last_item_s = 0.0
        self._last_request_s = 0.0

    @property
    def count(self) -> int:
        """Items including home, as MISSION_COUNT and MISSION_CURRENT.total + 1 say."""
        return len(self.items) + 1 if self.items else 0

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        mission_type = getattr(msg, "mission_type", MISSION)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        clear_all = kind == "MISSION_CLEAR_ALL" and mission_type == mavlink.MAV_MISSION_TYPE_ALL
        if mission_type != MISSION and not clear_all:
            return [self._ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
        if kind == "MISSION_COUNT":
            return self._start_upload(peer, msg.count, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(peer, msg, now_s)
        if kind == "MISSION_REQUEST_LIST":
            return [self.mav.mission_count_encode(*peer, self.count, MISSION)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._send_item(peer, msg.seq, kind == "MISSION_REQUEST_INT")
        if kind == "MISSION_CLEAR_ALL":
            if self._upload is not None or self.flying_mission():
                return [self._ack(peer, mavlink.MAV_MISSION_ERROR, mission_type)]
            self._replace([])
            return [self._ack(peer, mavlink.MAV_MISSION_ACCEPTED, mission_type)]
        return []  # MISSION_ACK closing a download

    def due(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """A request sent again, or the upload cancelled, when the ground station is silent."""
        if self._upload is None:
            return []
        if now_s - self._last_item_s >= UPLOAD_TIMEOUT_S:
            self._upload = None
            self.texts.append((mavlink.MAV_SEVERITY_WARNING, "Mission upload timeout"))
            return [self._ack(self._peer, mavlink.MAV_MISSION_OPERATION_CANCELLED)]
        if now_s - self._last_request_s >= RESEND_S:
            return [self._request(now_s)]
        return []

    # --- upload -------------------------------------------------------------------------------

    def _start_upload(
        self, peer: tuple[int, int], count: int, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        if count == 0:
            self._upload = None
            if self.flying_mission():
                return [self._ack(peer, mavlink.MAV_MISSION_ERROR)]
            self._replace([])
            return [self._ack(peer, mavlink.MAV_MISSION_ACCEPTED)]
        self._upload, self._count, self._peer = [], count, peer
        self._last_item_s = now_s
        return [self._request(now_s)]

    def _request(self, now_s: float) -> mavlink.MAVLink_message:
        self._last_request_s = now_s
        return self.mav.mission_request_encode(*self._peer, len(self._upload), MISSION)

    def _item(
        self, peer: tuple[int, int], msg: mavlink.MAVLink_message, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        if self._upload is None or peer != self._peer:
            return [self._ack(peer, mavlink.MAV_MISSION_ERROR)]
        if msg.seq != len(self._upload):
            return [self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = item_of(msg)
        refusal = None if msg.seq == 0 else check_item(item)  # item 0 is home: any will do
        if refusal is not None:
            self._upload = None
            return [self._ack(peer, refusal)]
        self._upload.append(item)
        self._last_item_s = now_s
        if len(self._upload) < self._count:
            return [self._request(now_s)]
        uploaded, self._upload = self._upload[1:], None
        self._replace(uploaded)
        self.texts.append((mavlink.MAV_SEVERITY_INFO, "Flight plan received"))
        return [self._ack(peer, mavlink.MAV_MISSION_ACCEPTED)]

    def _replace(self, items: list[Item]) -> None:
        self.items = items
        home = NavItem(mavlink.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0), None)
        nav = [nav_item(item, self.origin) for item in items]
        self.on_mission([home, *nav] if items else [])

    # --- download -----------------------------------------------------------------------------

    def _send_item(
        self, peer: tuple[int, int], seq: int, as_int: bool
    ) -> list[mavlink.MAVLink_message]:
        if not 0 <= seq < max(self.count, 1):
            return [self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = self.home() if seq == 0 else self.items[seq - 1]
        x, y = (item.x, item.y) if as_int else (item.x / 1e7, item.y / 1e7)
        encode = self.mav.mission_item_int_encode if as_int else self.mav.mission_item_encode
        return [
            encode(
                *peer,
                seq,
                item.frame,
                item.command,
                0,
                item.autocontinue,
                *item.params,
                x,
                y,
                item.z,
                MISSION,
            )
        ]

    def _ack(
        self, peer: tuple[int, int], result: int, mission_type: int = MISSION
    ) -> mavlink.MAVLink_message:
        return self.mav.mission_ack_encode(*peer, result, mission_type)
