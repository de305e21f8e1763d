"""Table I and Eq. 2 of the paper (§II.B.3)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mav_master.config import load_master
from mav_master.lab.learner_config import load_learner
from mav_master.lab.reward import distance_reward, shaping

TABLE = load_learner().reward
FORMULA = dataclasses.replace(TABLE, mode="formula")
RADIUS = load_master().mission.goal_radius_m  # Table I: d < 0.4 m

# (a distance inside the band, the printed total): Table I.
PRINTED = [(2.0, 11.4), (7.0, 9.0), (12.0, 7.7), (17.0, 7.0), (22.0, 6.3), (27.0, 5.6), (33.0, 3.5)]


@pytest.mark.parametrize(("d", "total"), PRINTED)
def test_table_mode_gives_the_printed_totals(d: float, total: float) -> None:
    assert distance_reward(d, TABLE, RADIUS) == total


def test_every_printed_total_is_eq2_at_5m() -> None:
    for growth, base, total in zip(
        TABLE.band_growth, TABLE.band_base, TABLE.band_total, strict=True
    ):
        assert base * (1 - math.exp(-growth / 5.0)) == pytest.approx(total, abs=0.1)


def test_formula_mode_is_eq2_at_the_real_distance() -> None:
    assert distance_reward(2.0, FORMULA, RADIUS) == pytest.approx(12 * (1 - math.exp(-15 / 2.0)))
    assert distance_reward(33.0, FORMULA, RADIUS) == pytest.approx(6 * (1 - math.exp(-4.5 / 33.0)))


def test_the_goal_and_beyond_35m() -> None:
    for config in (TABLE, FORMULA):
        assert distance_reward(0.39, config, RADIUS) == 1000.0
        assert distance_reward(40.0, config, RADIUS) == pytest.approx(-0.4)  # -d/100


def test_closer_or_farther_in_two_consecutive_actions() -> None:
    assert shaping([9.0, 8.0, 7.0], TABLE) == 0.3
    assert shaping([7.0, 8.0, 9.0], TABLE) == -2.0
    assert shaping([9.0, 8.0, 8.5], TABLE) == 0.0
    assert shaping([8.0, 7.0], TABLE) == 0.0
    assert TABLE.collision == -10.0
