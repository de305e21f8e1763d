"""The autopilot's failsafes that a companion computer relies on, as ArduCopter's
(events.cpp, ekf_check.cpp, AP_BattMonitor), checked at 10 Hz:

- *Battery*: in flight, BATT_LOW_VOLT undercut for BATT_LOW_TIMER, or less than BATT_LOW_MAH
  left, warns once ("Battery 1 is low"), then lands or returns as BATT_FS_LOW_ACT says, or
  disarms a vehicle on the ground.
- *GCS*: with FS_GCS_ENABLE set, once a HEARTBEAT from MAV_GCS_SYSID has been heard, none for
  FS_GCS_TIMEOUT lands (5) or returns (1) a flying vehicle, lets a landing go on, and disarms
  one on the ground. A heartbeat again clears it; the vehicle stays in the failsafe's mode.
- *EKF*: the position estimate's variance ratio over FS_EKF_THRESH for a second, in a mode
  that needs a position (GUIDED, LOITER, BRAKE, RTL, AUTO), lands (FS_EKF_ACTION 1). The
  navigation here is the airframe's truth; what stands for the EKF's growing uncertainty is
  a ratio that rises at EKF_VARIANCE_PER_S from when the GPS loses its 3D fix, and is 0
  with one: the failsafe trips about five seconds after the fix is lost.

Each check reads a ``VehicleState`` of its autopilot and returns what it decided
(``Decision``): what to say in ArduCopter's words (STATUSTEXT), a mode to enter, or to disarm;
the autopilot carries it out (autopilot.py), and a failsafe's LAND there holds its height for
FAILSAFE_LAND_PAUSE_S before it descends, as ArduCopter's does.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from flightsim.autopilot.modes import NEEDS_POSITION
from flightsim.physics.battery import Battery
from mav_common.protocol import GPS_FIX_3D, Mode

CHECK_EVERY_S = 0.1  # ArduCopter runs both checks at 10 Hz
EKF_VARIANCE_PER_S = 0.2  # the variance ratio's rise without a 3D fix
EKF_TRIP_S = 1.0  # over the threshold this long: ekf_check's ten bad iterations
GCS_ACTIONS = {1: Mode.RTL, 5: Mode.LAND}  # FS_GCS_ENABLE's supported values
BATT_FS_ACTIONS = {0: None, 1: Mode.LAND, 2: Mode.RTL}  # BATT_FS_LOW_ACT: what is supported


class VehicleState(NamedTuple):
    """What the checks read of their autopilot at one check."""

    time_s: float
    params: Any  # the autopilot's CopterParams
    armed: bool
    landed: bool
    mode: Mode
    battery: Battery | None
    fix_type: int  # the GPS's


class Decision(NamedTuple):
    """What one check decided: its autopilot enters ``mode`` (a failsafe's) or disarms, and
    says ``text`` (MAV_SEVERITY, text)."""

    text: tuple[int, str] | None
    mode: Mode | None = None
    disarm: bool = False


def _said(severity: int, text: str) -> Decision:
    return Decision((severity, text))


class Failsafes:
    """The battery, GCS and EKF failsafes' state for one autopilot."""

    def __init__(self) -> None:
        self.gcs_heard_s: float | None = None  # the last HEARTBEAT from MAV_GCS_SYSID
        self.gcs_active = False
        self.ekf_variance = 0.0  # the position variance ratio
        self.ekf_over_since_s: float | None = None
        self.ekf_active = False
        self._fix_lost_s: float | None = None
        self.battery_low: str | None = None  # why the low-battery failsafe fired
        self._battery_low_since_s: float | None = None
        self.next_check_s = 0.0  # the checks are due from then

    def heard(self, sysid: int, gcs_sysid: float, time_s: float) -> Decision | None:
        """A HEARTBEAT from ``sysid`` arrived: the GCS's, if it is ``gcs_sysid``
        (MAV_GCS_SYSID)."""
        if sysid != int(gcs_sysid):
            return None
        self.gcs_heard_s = time_s
        if not self.gcs_active:
            return None
        self.gcs_active = False
        return _said(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe Cleared")

    def check(self, vehicle: VehicleState) -> list[Decision]:
        """The checks, due at ``next_check_s``, in ArduCopter's order: each later one sees
        what the earlier ones decided (a disarm, a mode)."""
        self.next_check_s = vehicle.time_s + CHECK_EVERY_S
        decisions: list[Decision] = []
        for check in (self._check_battery, self._check_gcs, self._check_ekf):
            for decision in check(vehicle):
                decisions.append(decision)
                if decision.disarm:
                    vehicle = vehicle._replace(armed=False)
                if decision.mode is not None:
                    vehicle = vehicle._replace(mode=decision.mode)
        return decisions

    def _check_battery(self, vehicle: VehicleState) -> list[Decision]:
        """The low-battery failsafe, once: warn, then BATT_FS_LOW_ACT's mode while flying, or
        disarm on the ground."""
        battery, time_s = vehicle.battery, vehicle.time_s
        if battery is None or self.battery_low is not None or not vehicle.armed:
            self._battery_low_since_s = None  # ArduPilot watches the battery in flight only
            return []
        p = vehicle.params
        if p.BATT_LOW_VOLT > 0 and battery.voltage_v < p.BATT_LOW_VOLT:
            if self._battery_low_since_s is None:
                self._battery_low_since_s = time_s
        else:
            self._battery_low_since_s = None
        low_voltage = (
            self._battery_low_since_s is not None
            and time_s - self._battery_low_since_s >= p.BATT_LOW_TIMER
        )
        low_capacity = (
            p.BATT_LOW_MAH > 0 and p.BATT_CAPACITY - battery.consumed_mah < p.BATT_LOW_MAH
        )
        if not (low_voltage or low_capacity):
            return []
        self.battery_low = (
            f"Battery 1 is low {battery.voltage_v:.2f}V used {battery.consumed_mah:.0f} mAh"
        )
        decisions = [_said(mavlink.MAV_SEVERITY_WARNING, self.battery_low)]
        action = BATT_FS_ACTIONS[int(p.BATT_FS_LOW_ACT)]
        if action is None:
            return decisions
        if vehicle.landed:
            decisions.append(Decision(None, disarm=True))
        elif vehicle.mode != Mode.LAND and vehicle.mode != action:
            decisions.append(Decision(None, mode=action))
        return decisions

    def _check_gcs(self, vehicle: VehicleState) -> list[Decision]:
        p = vehicle.params
        if not p.FS_GCS_ENABLE or self.gcs_heard_s is None or self.gcs_active:
            return []
        if vehicle.time_s - self.gcs_heard_s <= p.FS_GCS_TIMEOUT:
            return []
        self.gcs_active = True
        if not vehicle.armed:
            return []
        severity = mavlink.MAV_SEVERITY_CRITICAL
        if vehicle.landed:
            return [Decision((severity, "GCS Failsafe - Disarming"), disarm=True)]
        if vehicle.mode == Mode.LAND:
            return [_said(severity, "GCS Failsafe - Continuing Landing")]
        return [Decision((severity, "GCS Failsafe"), mode=GCS_ACTIONS[int(p.FS_GCS_ENABLE)])]

    def _check_ekf(self, vehicle: VehicleState) -> list[Decision]:
        time_s, severity = vehicle.time_s, mavlink.MAV_SEVERITY_CRITICAL
        if vehicle.fix_type >= GPS_FIX_3D or not vehicle.armed:
            self._fix_lost_s = None
            self.ekf_variance = 0.0
        elif self._fix_lost_s is None:
            self._fix_lost_s = time_s
        else:
            self.ekf_variance = (time_s - self._fix_lost_s) * EKF_VARIANCE_PER_S
        over = self.ekf_variance >= vehicle.params.FS_EKF_THRESH
        if not over:
            self.ekf_over_since_s = None
            if self.ekf_active:
                self.ekf_active = False
                return [_said(severity, "EKF Failsafe Cleared")]
            return []
        decisions = []
        if self.ekf_over_since_s is None:
            self.ekf_over_since_s = time_s
            decisions.append(_said(severity, "EKF variance"))
        if self.ekf_active or time_s - self.ekf_over_since_s < EKF_TRIP_S:
            return decisions
        self.ekf_active = True
        if vehicle.landed or vehicle.mode not in NEEDS_POSITION:
            return decisions
        decisions.append(Decision((severity, "EKF Failsafe: changed to LAND Mode"), mode=Mode.LAND))
        return decisions
