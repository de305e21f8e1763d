"""How a flight ends: a decision period's, an episode's or a mission's outcome, and the exit
code a mission's command reports it by."""

from __future__ import annotations

import enum


class Outcome(enum.StrEnum):
    """How a decision period, an episode or a mission ended; its value is what the logs and
    reports show."""

    GOAL = "goal"  # the estimated midpoint within the goal radius
    FAILURE = "failure"  # a collision, a touch or a drop, which only a simulated world knows
    OUT_OF_AREA = "out of area"  # the pair left the training area
    TIMEOUT = "timeout"  # an episode's decisions ran out first
    # An episode the master aborted, as a live mission would, both landing together:
    POSITION_FAULT = "position_fault"  # the estimates lost, or further apart than the tethers
    PAIR_FAULT = "pair_fault"  # a drone left the master's control (pair_failsafe.py)
    DROPPED = "dropped"  # the drones' shares say the object dropped (load_estimator.py)
    ABORTED = "aborted"  # any other mission error: a take-off not made, a command refused


class ExitCode(enum.IntEnum):
    """The exit code of ``mav-master fly`` and ``mav-master session``; a refused input is 2 and
    Ctrl-C 130, as for every command (mav_common/cli.py)."""

    DELIVERED = 0  # the object at the goal, both landed
    MISSED = 1  # a session that flew to its end without delivering, with no fault made
    ABORTED = 3  # any other abort: both landed together
    DROPPED = 4  # the object dropped: both landed
