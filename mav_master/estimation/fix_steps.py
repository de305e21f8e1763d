"""A jump of a drone's GPS fixes that their own velocities did not make: the start of a
glitch, however small against the receiver's noise.

A glitch moves a fix, not its velocity (GPS_RAW_INT's ``vel`` and ``cog`` come from the
carrier's Doppler, not from the positions). So each fix less the track its velocities draw,
fix to fix, is the receiver's noise, and any glitch since the track began; wind and gusts
move the fixes and the velocities alike, and leave it alone. The mean of the last ``window``
of those less the mean of the ``window`` before is the step between them, with a mean's noise
on each side: ``window`` fixes bring a step of noise sigma down to sigma sqrt(2 / window).
The sigma is the least the receiver was measured at over the two windows: a glitch taken in
by the estimate swells the noise measured from it.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class FixSteps:
    """The last ``2 window`` fixes of one receiver, against their velocities' track."""

    def __init__(self, window: int) -> None:
        self.window = window
        self._offs: deque[np.ndarray] = deque(maxlen=2 * window)
        self._sigmas_m: deque[float] = deque(maxlen=2 * window)
        self._track_ne_m: np.ndarray | None = None
        self._last: tuple[float, np.ndarray] | None = None  # the last fix's time and velocity

    def add(
        self, time_s: float, pos_ne_m: np.ndarray, vel_ne_mps: np.ndarray, sigma_m: float
    ) -> None:
        """One new fix (each GPS epoch once), the receiver's noise then ``sigma_m`` an axis."""
        if self._last is None or self._track_ne_m is None:
            self._track_ne_m = pos_ne_m.copy()
        else:
            last_s, last_vel = self._last
            self._track_ne_m = self._track_ne_m + (time_s - last_s) * (last_vel + vel_ne_mps) / 2.0
        self._last = (time_s, vel_ne_mps.copy())
        self._offs.append(pos_ne_m - self._track_ne_m)
        self._sigmas_m.append(sigma_m)

    def clear(self) -> None:
        """Forget the fixes so far: a step already taken up is not found again."""
        self._offs.clear()
        self._sigmas_m.clear()
        self._track_ne_m = self._last = None

    @property
    def step_ne_m(self) -> np.ndarray | None:
        """The last ``window`` fixes' mean less the mean of the ``window`` before, north and
        east; None until there are ``2 window``."""
        if len(self._offs) < 2 * self.window:
            return None
        offs = np.array(self._offs)
        return offs[self.window :].mean(axis=0) - offs[: self.window].mean(axis=0)

    def least_step_m(self, sigmas: float) -> float:
        """A step this long is ``sigmas`` of a mean's noise on each axis."""
        return sigmas * min(self._sigmas_m, default=math.inf) * math.sqrt(2.0 / self.window)
