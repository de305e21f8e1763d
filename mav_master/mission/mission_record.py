"""What the master says of its mission into its own autopilot link, so that its tlog carries
it: the goal (three NAMED_VALUE_FLOATs, as ground stations plot them), the policy and state
frame it flies (a STATUSTEXT, said as the pair sets off), and each drone's share of the
object as it goes (two more). ``mav-master replay`` reads them back from the log.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GOAL_NAMES = ("goal_n_m", "goal_e_m", "goal_up_m")  # NAMED_VALUE_FLOAT's name: 10 characters
# Each drone's share of the object (estimation/load_estimator.py).
LOAD_NAMES = ("load1_n", "load2_n")
_TEXT = re.compile(r"^frame (\S+) policy (.*)$")
TEXT_CHARS = 50  # STATUSTEXT's text field


def named_value(time_boot_ms: int, name: str, value: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_named_value_float_message(time_boot_ms, name.encode(), value)


def record(
    goal_ned_m: tuple[float, float, float], policy: str, frame: str, time_boot_ms: int
) -> list[mavlink.MAVLink_message]:
    north, east, down = goal_ned_m
    values = [
        named_value(time_boot_ms, name, value)
        for name, value in zip(GOAL_NAMES, (north, east, -down), strict=True)
    ]
    text = f"frame {frame} policy {policy}"[:TEXT_CHARS]
    return [*values, mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, text.encode())]


@dataclass(frozen=True)
class MissionRecord:
    goal_ned_m: tuple[float, float, float] | None
    frame: str | None
    policy: str | None


def is_record_text(msg: mavlink.MAVLink_message) -> bool:
    """``msg`` is the STATUSTEXT a master says as the pair sets off toward the goal."""
    return msg.get_type() == "STATUSTEXT" and _TEXT.match(msg.text) is not None


def read_record(messages: list[mavlink.MAVLink_message]) -> MissionRecord:
    """The last mission said in ``messages`` (a master's own, in log order)."""
    goal: dict[str, float] = {}
    frame = policy = None
    for msg in messages:
        kind = msg.get_type()
        if kind == "NAMED_VALUE_FLOAT" and msg.name in GOAL_NAMES:
            goal[msg.name] = msg.value
        elif kind == "STATUSTEXT" and (said := _TEXT.match(msg.text)):
            frame, policy = said.groups()
    ned = None
    if len(goal) == len(GOAL_NAMES):
        ned = (goal["goal_n_m"], goal["goal_e_m"], -goal["goal_up_m"])
    return MissionRecord(ned, frame, policy)
