"""Each drone's flight pack: a LiPo whose charge drains with the motors' power.

The current is the avionics' draw, plus the hover current scaled by the motors' power, which
grows as thrust to the power 1.5 (momentum theory) and thrust as the collective throttle over
the hover throttle. The terminal voltage is the cells' open-circuit voltage at the remaining
charge (a piecewise-linear LiPo curve) less the current through the internal resistance,
with a little measurement noise. The pack's starting charge and the noise come from the seed.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from flightsim.config.world_config import BatteryConfig

BATTERY_RATE_HZ = 10  # ArduPilot reads its battery monitors at 10 Hz
# A LiPo cell's open-circuit voltage (V) against its state of charge (0..1).
_CHARGE = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0)
_CELL_V = (3.27, 3.5, 3.61, 3.7, 3.75, 3.83, 3.95, 4.1, 4.2)


class Battery:
    def __init__(self, config: BatteryConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        spread = abs(rng.normal(0.0, config.start_charge_sigma))
        self.charge = max(0.0, config.start_charge - spread)  # 0..1 of the capacity
        self.capacity_mah = config.capacity_mah  # SIM_BATT_CAP_AH changes it
        self.consumed_mah = 0.0
        self.energy_j = 0.0
        self.current_a = config.avionics_current_a
        self.voltage_v = self._terminal_v()

    def step(self, dt_s: float, armed: bool, throttle: float, hover_throttle: float) -> None:
        c = self.config
        motors_a = 0.0
        if armed and throttle > 0.0:
            motors_a = c.hover_current_a * (throttle / hover_throttle) ** 1.5
        self.current_a = c.avionics_current_a + motors_a
        used_mah = self.current_a * dt_s / 3.6
        self.consumed_mah += used_mah
        self.energy_j += self.voltage_v * self.current_a * dt_s
        self.charge = max(0.0, self.charge - used_mah / self.capacity_mah)
        self.voltage_v = self._terminal_v()

    def set_resting_voltage(self, volts: float) -> None:
        """SIM_BATT_VOLTAGE: the charge whose open-circuit voltage is ``volts`` (held within
        the LiPo curve's ends)."""
        cell_v = volts / self.config.cells
        if cell_v <= _CELL_V[0]:
            self.charge = _CHARGE[0]
        elif cell_v >= _CELL_V[-1]:
            self.charge = _CHARGE[-1]
        else:
            j = bisect_right(_CELL_V, cell_v) - 1
            slope = (_CHARGE[j + 1] - _CHARGE[j]) / (_CELL_V[j + 1] - _CELL_V[j])
            self.charge = _CHARGE[j] + slope * (cell_v - _CELL_V[j])
        self.voltage_v = self._terminal_v()

    def _terminal_v(self) -> float:
        c = self.config
        cell_v = _cell_v(self.charge)
        sag_v = self.current_a * c.internal_resistance_ohm
        return c.cells * cell_v - sag_v + float(self._rng.normal(0.0, c.voltage_noise_v))


def _cell_v(charge: float) -> float:
    """The cell's open-circuit voltage at ``charge``, linear between the curve's points and
    held beyond its ends: numpy.interp's arithmetic, for one value at a fraction of its cost."""
    if charge >= _CHARGE[-1]:
        return _CELL_V[-1]
    j = bisect_right(_CHARGE, charge) - 1
    if j < 0:
        return _CELL_V[0]
    slope = (_CELL_V[j + 1] - _CELL_V[j]) / (_CHARGE[j + 1] - _CHARGE[j])
    return slope * (charge - _CHARGE[j]) + _CELL_V[j]
