"""What a companion asks of one autopilot before it can rely on it: the firmware's release
(AUTOPILOT_VERSION, for the parameter names) and each stream it needs, at its rate.

ArduCopter streams nothing on a link that has not asked (its MAVn_ stream rates default to 0)
but its HEARTBEAT, once a second. So the heartbeat paces the asking: at each one, every
request whose message has not come yet is sent again (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE),
which is safe to repeat. ``missing`` names what has not come, for the companion's sentence
when its wait runs out.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.firmware import Firmware
from mav_common.protocol import AUTOPILOT_COMPID, command_long


class AutopilotRequests:
    """Drone ``sysid``'s streams, each message id at its interval (s), and (with
    ``ask_version``) its firmware's release."""

    def __init__(
        self, sysid: int, intervals_s: dict[int, float], ask_version: bool = False
    ) -> None:
        self.sysid = sysid
        self.intervals_s = dict(intervals_s)
        self.ask_version = ask_version
        self.firmware: Firmware | None = None
        self.asked: set[int] = set()  # message ids asked for at least once
        self.heard: set[int] = set()  # ... and come since: another link's rate does not count
        self.asks = 0  # heartbeats at which something was asked

    @property
    def complete(self) -> bool:
        return not self.missing()

    def missing(self) -> list[str]:
        """The messages asked for that have not come."""
        names = [
            mavlink.mavlink_map[msg_id].msgname
            for msg_id in self.intervals_s
            if msg_id not in self.heard
        ]
        if self.ask_version and self.firmware is None:
            names.append("AUTOPILOT_VERSION")
        return names

    def on_message(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """Take note of one message from the autopilot; the requests to send now (at its
        HEARTBEAT, for whatever has not come)."""
        if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != AUTOPILOT_COMPID:
            return []
        msg_id = msg.get_msgId()
        if msg_id in self.asked:
            self.heard.add(msg_id)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.firmware = Firmware.of(msg)
        if msg_id != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return []
        due = [msg_id for msg_id in self.intervals_s if msg_id not in self.heard]
        self.asked.update(due)
        asks = [
            command_long(
                self.sysid,
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                msg_id,
                self.intervals_s[msg_id] * 1e6,
            )
            for msg_id in due
        ]
        if self.ask_version and self.firmware is None:
            asks.append(
                command_long(
                    self.sysid,
                    mavlink.MAV_CMD_REQUEST_MESSAGE,
                    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                )
            )
        self.asks += bool(asks)
        return asks

    def describe_missing(self) -> str:
        return (
            f"drone {self.sysid}'s autopilot has not sent {', '.join(self.missing())}, "
            f"asked at {self.asks} of its heartbeats"
        )
