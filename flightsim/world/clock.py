"""How simulated time relates to the wall clock: lockstep (as fast as possible) or real time xN."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def wait(self, sim_time_s: float) -> None:
        """Return once the wall clock has caught up with ``sim_time_s``."""


class Lockstep:
    """Never waits: the simulation runs as fast as the CPU allows, deterministically."""

    def wait(self, sim_time_s: float) -> None:
        return None


class RealTime:
    """Paces simulated time to the wall clock times ``speedup``."""

    def __init__(self, speedup: float = 1.0) -> None:
        if not speedup > 0.0:
            raise ValueError("speedup must be positive")
        self.speedup = speedup
        self._start_wall_s = self._created_wall_s = time.monotonic()

    def wait(self, sim_time_s: float) -> None:
        delay = self.wall_deadline(sim_time_s) - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)

    def wall_deadline(self, sim_time_s: float) -> float:
        """The monotonic wall time at which ``sim_time_s`` is due."""
        return self._start_wall_s + sim_time_s / self.speedup

    def slip(self, sim_time_s: float, keep_s: float = 0.0) -> None:
        """If ``sim_time_s`` is overdue by more than ``keep_s`` of simulated time, make it
        overdue by ``keep_s``: the time behind beyond that is not caught up."""
        latest = time.monotonic() - (sim_time_s + keep_s) / self.speedup
        self._start_wall_s = max(self._start_wall_s, latest)

    def elapsed_s(self) -> float:
        """Wall time since the clock started."""
        return time.monotonic() - self._created_wall_s
