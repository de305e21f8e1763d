"""One command to the drones, until each has done it: its sends, their re-sends, and what each
drone's answers and its own reports say.

Safe to repeat: a drone that has not answered is sent the command again after twice its round
trip (at least ACK_RETRY_S), then after twice as long each time up to ACK_RETRY_MAX_S
(``confirmation`` counting the sends), so that a lossy link or a busy machine costs time, not
the mission. A drone has done it on an ACCEPTED of any send, or as soon as a report of its own
sent after the command (HEARTBEAT; EXTENDED_SYS_STATE for a take-off or a landing) shows what
the command asks for, whether or not an acknowledgement got through. A refusal stands only
when the drone's next report does not show it: the refusal of a repeat whose first send took
effect (already armed, in the mode, flying) is success.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import command_long

ACK_TIMEOUT_S = 5.0  # simulated seconds for every addressed drone to acknowledge a command
# An unanswered command is sent again after twice the drone's round trip (TIMESYNC), at least
# this much simulated time, and each further time after twice as long as the last, but never
# more than ACK_RETRY_MAX_S apart: a busy machine's slower round trips get fewer re-sends,
# and a lossy link still ten or so within ACK_TIMEOUT_S (at 20 % loss each way, a send and
# its answer both pass 64 % of the time: five sends all fail one time in 160, ten in 27,000).
ACK_RETRY_S = 0.25
ACK_RETRY_MAX_S = ACK_TIMEOUT_S / 10
_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
_UP = (mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_IN_AIR)
_COMING_DOWN = (mavlink.MAV_LANDED_STATE_LANDING, mavlink.MAV_LANDED_STATE_ON_GROUND)


class CommandLink(Protocol):
    """What an exchange needs of the link it runs over (pair_link.PairLink): the drones' answers
    and reports as the link has noted them, its clock, and a way to send."""

    time_s: float  # the master's clock, simulated seconds
    serial: int  # counts the messages handled
    # Per (sysid, command): each acknowledgement's result, with its message's serial.
    acks: dict[tuple[int, int], list[tuple[int, int]]]
    report_serial: dict[tuple[int, str], int]  # (sysid, kind): the newest report's serial
    armed: dict[int, bool]
    modes: dict[int, int]
    landed_states: dict[int, int]

    def send(self, sysid: int, msg: mavlink.MAVLink_message) -> None: ...

    def round_trip_s(self, sysid: int) -> float: ...


class CommandExchange:
    """A COMMAND_LONG to ``sysids`` over ``link``: ``step`` sends what is due and says
    whether every drone has done it or refused (``refused``: each refusal's MAV_RESULT)."""

    def __init__(
        self, link: CommandLink, sysids: tuple[int, ...], command: int, params: tuple[float, ...]
    ) -> None:
        self.link = link
        self.sysids = sysids
        self.command = command
        self.params = params
        self.name = mavlink.enums["MAV_CMD"][command].name
        self.effect = _EFFECTS.get(command)
        self.first_serial = link.serial  # reports after it were sent after the command
        self.sent = dict.fromkeys(sysids, 0)
        self.next_send_s = dict.fromkeys(sysids, -math.inf)
        self.done: set[int] = set()
        self.refused: dict[int, int] = {}

    @property
    def sends(self) -> int:
        return sum(self.sent.values())

    def step(self) -> bool:
        link = self.link
        for sysid in self.sysids:
            if sysid not in self.done and sysid not in self.refused:
                self._settle(sysid)
            due = sysid not in self.done and not link.acks.get((sysid, self.command))
            if due and link.time_s >= self.next_send_s[sysid]:
                self._send(sysid)
        return len(self.done) + len(self.refused) == len(self.sysids)

    def _send(self, sysid: int) -> None:
        link, n = self.link, self.sent[sysid]
        link.send(sysid, command_long(sysid, self.command, *self.params, confirmation=n))
        retry_s = max(ACK_RETRY_S, 2.0 * link.round_trip_s(sysid))
        self.next_send_s[sysid] = link.time_s + min(retry_s * 2**n, ACK_RETRY_MAX_S)
        self.sent[sysid] = n + 1

    def _settle(self, sysid: int) -> None:
        """Done, refused, or neither yet, by the drone's answers and its reports."""
        results = self.link.acks.get((sysid, self.command), [])
        if any(result == _ACCEPTED for result, _ in results):
            self.done.add(sysid)
            return
        if self.effect is None:
            if results:
                self.refused[sysid] = results[0][0]
            return
        kind, shows = self.effect
        reported = self.link.report_serial.get((sysid, kind), -1)
        if reported > self.first_serial and shows(self.link, sysid, self.params):
            self.done.add(sysid)
        elif results and reported > results[0][1]:  # its report after the refusal
            self.refused[sysid] = results[0][0]


# What a command brings about, as the drone reports it: the report's kind, and whether the
# newest one shows it (the link, the drone's sysid, the command's params).
_EFFECTS: dict[int, tuple[str, Callable[[CommandLink, int, tuple[float, ...]], bool]]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: (
        "HEARTBEAT",
        lambda link, s, p: link.armed.get(s) == bool(p[0]),
    ),
    mavlink.MAV_CMD_DO_SET_MODE: ("HEARTBEAT", lambda link, s, p: link.modes.get(s) == p[1]),
    mavlink.MAV_CMD_NAV_TAKEOFF: (
        "EXTENDED_SYS_STATE",
        lambda link, s, p: link.landed_states.get(s) in _UP,
    ),
    mavlink.MAV_CMD_NAV_LAND: (
        "EXTENDED_SYS_STATE",
        lambda link, s, p: link.landed_states.get(s) in _COMING_DOWN,
    ),
}
