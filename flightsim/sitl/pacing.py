"""Holding the world back for the clients that keep pace with it, over MAVLink TIMESYNC.

Every REQUEST_EVERY_S of simulated time the SITL asks each vehicle's clients for the time, as
ArduPilot does: a TIMESYNC with tc1 = 0 and ts1 the vehicle's clock in ns. A client that
answers (tc1 its own clock, ts1 echoed; MAVSDK, MAVROS and both companions here do) has read
the vehicle's messages up to that instant. The world runs at most LAG_S of simulated time
ahead of the last answer of every such client, so that on a loaded machine the flight slows
down instead of running away from its companions: at a speed-up of 20, a tenth of a second
of wall time is two seconds of their timeouts. A client that has gone, or that has not
answered for STALL_WALL_S of wall time, is no longer waited for.

An answer counts if it echoes a request sent within STALL_WALL_S of wall time. At a speed-up
no machine keeps, a client reading its backlog answers requests thousands old, and the world
then waits until it has caught up.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

REQUEST_EVERY_S = 0.05  # simulated time between TIMESYNC requests
LAG_S = 0.1  # simulated time the world may run ahead of a pacing client's last answer
STALL_WALL_S = 2.0  # wall time without an answer after which a client is not waited for


@dataclass
class _Client:
    answered_s: float  # the simulated time of the newest request it answered
    answered_wall_s: float  # when that answer came (monotonic)


class Pacing:
    """Which clients the world waits for, by (vehicle index, client id)."""

    def __init__(self) -> None:
        self._clients: dict[tuple[int, int], _Client] = {}
        self._requests: deque[tuple[int, float]] = deque()  # (ts1 in ns, wall time sent)
        self._requested_ns: set[int] = set()  # the ts1 of each request still kept
        self._next_request_s = 0.0
        self.held_wall_s = 0.0  # wall time the world has waited for its clients

    def request(self, now_s: float, wall_s: float) -> int | None:
        """The ts1 (ns) of a TIMESYNC request to send at ``now_s``, if one is due."""
        if now_s + 1e-9 < self._next_request_s:
            return None
        self._next_request_s = now_s + REQUEST_EVERY_S
        ts1_ns = round(now_s * 1e9)
        self._requests.append((ts1_ns, wall_s))
        self._requested_ns.add(ts1_ns)
        while wall_s - self._requests[0][1] > STALL_WALL_S:
            self._requested_ns.discard(self._requests.popleft()[0])
        return ts1_ns

    def answered(self, client: tuple[int, int], ts1_ns: int, wall_s: float) -> bool:
        """Note an answer from ``client``; True for its first (it is waited for from now
        on). An answer to no request of ours is ignored."""
        if ts1_ns not in self._requested_ns:
            return False
        first = client not in self._clients
        known = self._clients.get(client)
        answered_s = ts1_ns / 1e9
        if known is None or answered_s >= known.answered_s:
            self._clients[client] = _Client(answered_s, wall_s)
        return first

    def gone(self, client: tuple[int, int]) -> None:
        self._clients.pop(client, None)

    def waiting_for(self, now_s: float, wall_s: float) -> tuple[int, int] | None:
        """A client that the world at ``now_s`` is too far ahead of, if any."""
        for client, state in self._clients.items():
            if now_s - state.answered_s > LAG_S and wall_s - state.answered_wall_s <= STALL_WALL_S:
                return client
        return None

    def stalled(self, wall_s: float) -> list[tuple[int, int]]:
        """The clients silent for more than STALL_WALL_S, now forgotten: not waited for
        until they answer again."""
        silent = [c for c, s in self._clients.items() if wall_s - s.answered_wall_s > STALL_WALL_S]
        for client in silent:
            del self._clients[client]
        return silent
