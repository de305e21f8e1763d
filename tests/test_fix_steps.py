"""A jump of the fixes that their velocities did not make, whatever the drone does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mav_master.estimation.fix_steps import FixSteps

RATE_HZ = 5.0
SIGMA_M = 1.2  # a receiver twice as noisy as world.toml's
WINDOW = 15


def _fly(seconds: float, jump_at_s: float | None, jump_ne_m=(3.0, 0.0), seed: int = 0):
    """A drone weaving through gusts (its velocity swinging by 3 m/s), its fixes noisy, and
    from ``jump_at_s`` on, shifted by ``jump_ne_m``; each fix's step."""
    rng = np.random.default_rng(seed)
    steps = FixSteps(WINDOW)
    found = []
    for k in range(int(seconds * RATE_HZ)):
        t = k / RATE_HZ
        vel = np.array([1.0 + 3.0 * math.sin(1.3 * t), 3.0 * math.cos(0.7 * t)])
        pos = np.array([t + 3.0 / 1.3 * (1.0 - math.cos(1.3 * t)), 3.0 / 0.7 * math.sin(0.7 * t)])
        fix = pos + rng.normal(0.0, SIGMA_M, 2)
        if jump_at_s is not None and t >= jump_at_s:
            fix = fix + np.array(jump_ne_m)
        steps.add(t, fix, vel + rng.normal(0.0, 0.2, 2), SIGMA_M)
        found.append(steps.step_ne_m)
    return steps, found


def test_no_step_is_found_in_noise_and_manoeuvres() -> None:
    steps, found = _fly(120.0, None)
    least_m = steps.least_step_m(6.0)
    assert least_m == pytest.approx(6.0 * SIGMA_M * math.sqrt(2.0 / WINDOW))
    assert max(float(np.linalg.norm(s)) for s in found if s is not None) < least_m


def test_a_small_jump_is_found_whole_once_a_window_has_passed_it() -> None:
    steps, found = _fly(30.0, 20.0)
    at = int(20.0 * RATE_HZ) + WINDOW - 1  # the jump's first fix is the newest window's first
    assert found[at] == pytest.approx([3.0, 0.0], abs=1.0)
    assert float(np.linalg.norm(found[at])) > steps.least_step_m(6.0)


def test_nothing_is_found_before_two_windows_nor_after_a_clear() -> None:
    steps, found = _fly(2 * WINDOW / RATE_HZ - 0.1, None)
    assert all(s is None for s in found)
    steps.clear()
    assert steps.step_ne_m is None


def test_a_glitch_that_swells_the_measured_noise_is_judged_by_the_noise_before_it() -> None:
    steps = FixSteps(WINDOW)
    for k in range(2 * WINDOW):
        jumped = k >= WINDOW
        fix = np.array([3.0 if jumped else 0.0, 0.0])
        steps.add(k / RATE_HZ, fix, np.zeros(2), 2.0 * SIGMA_M if jumped else SIGMA_M)
    assert steps.step_ne_m == pytest.approx([3.0, 0.0])
    assert steps.least_step_m(6.0) == pytest.approx(6.0 * SIGMA_M * math.sqrt(2.0 / WINDOW))
