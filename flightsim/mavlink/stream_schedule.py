"""When each of a vehicle's streams is due: its interval, as a link asked for it
(SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM), and the simulated time it is next sent."""

from __future__ import annotations

import math

from flightsim.mavlink.telemetry import DEFAULT_INTERVALS_S, ON_REQUEST_INTERVAL_S


class StreamSchedule:
    """Each stream's interval (s) and next time due; ``unasked``: the streams sent before any
    link asks (ArduCopter's heartbeat)."""

    def __init__(self, unasked: dict[int, float]) -> None:
        self.intervals_s = dict(unasked)
        self._next_due_s: dict[int, float] = {}
        self._soonest_due_s = 0.0  # the earliest of _next_due_s: no stream is due before it

    @property
    def next_due_s(self) -> float:
        """No stream is due before this (simulated); 0 when a rate has just changed."""
        return self._soonest_due_s

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        """As SET_MESSAGE_INTERVAL's param2: -1 stops the stream, 0 is its default rate."""
        if interval_us < 0:
            self.intervals_s.pop(msg_id, None)
        elif interval_us == 0:
            self.intervals_s[msg_id] = DEFAULT_INTERVALS_S.get(msg_id, ON_REQUEST_INTERVAL_S)
        else:
            self.intervals_s[msg_id] = interval_us / 1e6
        self._next_due_s.pop(msg_id, None)
        self._soonest_due_s = 0.0

    def due(self, now_s: float) -> list[int]:
        """The streams due at ``now_s``, each then scheduled its interval later."""
        if now_s + 1e-9 < self._soonest_due_s:
            return []
        next_due_s, due = self._next_due_s, []
        for msg_id, interval in self.intervals_s.items():
            if now_s + 1e-9 >= next_due_s.get(msg_id, 0.0):
                next_due_s[msg_id] = now_s + interval
                due.append(msg_id)
        self._soonest_due_s = min(
            (next_due_s.get(msg_id, 0.0) for msg_id in self.intervals_s), default=math.inf
        )
        return due
