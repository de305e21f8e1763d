"""The flight pack's LiPo curve (flightsim/physics/battery.py)."""

from __future__ import annotations

import numpy as np

from flightsim.physics.battery import _CELL_V, _CHARGE, _cell_v


def test_the_cell_voltage_is_numpy_interp_bit_for_bit() -> None:
    """At every charge from empty to full, at the curve's own points and beyond its ends, the
    cell's voltage is exactly numpy.interp's."""
    charges = [i / 10_000 for i in range(10_001)] + [*_CHARGE, -0.5, 1.5, 0.123456789]
    for charge in charges:
        assert _cell_v(charge) == float(np.interp(charge, _CHARGE, _CELL_V)), charge
