"""ArduCopter's pre-arm checks as this autopilot has them (AP_Arming): why arming would be
refused, in ArduCopter's words, and the reminder of it while disarmed."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from flightsim.physics.battery import Battery
from mav_common.protocol import GPS_FIX_3D

PREARM_DISPLAY_S = 30.0  # AP_Arming's PREARM_DISPLAY_PERIOD: a failing check said this often


class ArmingChecks:
    """One autopilot's pre-arm checks; SYS_STATUS's pre-arm bit reports the same."""

    def __init__(self) -> None:
        self._next_text_s = 0.0

    @staticmethod
    def failure(
        params: Any,
        fix_type: int,
        origin_set: bool,
        landed: bool,
        battery: Battery | None,
        battery_low: str | None,
    ) -> str | None:
        """Why the checks fail, without their "PreArm: " or "Arm: " (None: they pass), for
        the autopilot's CopterParams, its GPS fix, whether EKF3 has its origin, whether it
        is on the ground, its battery and the low-battery failsafe's reason."""
        if not params.ARMING_CHECK:
            return None
        if fix_type < GPS_FIX_3D:
            return "GPS 1: Bad fix"
        if not origin_set:
            return "Need Position Estimate"
        if not landed:
            return "Vehicle not on the ground"
        if battery is not None:
            volts = battery.voltage_v
            if params.BATT_ARM_VOLT > 0 and volts < params.BATT_ARM_VOLT:
                return f"Battery 1 below minimum arming voltage {volts:.2f}V"
            if params.BATT_LOW_VOLT > 0 and volts < params.BATT_LOW_VOLT:
                return f"Battery 1 low voltage failsafe {volts:.2f}V"
            if battery_low is not None:
                return "Battery 1 low battery failsafe"
        return None

    def reminder(self, time_s: float, failure: Callable[[], str | None]) -> str | None:
        """What to say at ``time_s`` while disarmed: the failing check (``failure()``), every
        PREARM_DISPLAY_S, as "PreArm: ..."; None when nothing is due or the checks pass."""
        if time_s < self._next_text_s:
            return None
        reason = failure()
        if reason is None:
            return None
        self._next_text_s = time_s + PREARM_DISPLAY_S
        return f"PreArm: {reason}"
