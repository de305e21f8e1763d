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

A failsafe's LAND holds its height for FAILSAFE_LAND_PAUSE_S before it descends, as
ArduCopter's does. Each says what it did in ArduCopter's words (STATUSTEXT).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import GPS_FIX_3D, Mode

if TYPE_CHECKING:
    from flightsim.autopilot import Autopilot

CHECK_EVERY_S = 0.1  # ArduCopter runs both checks at 10 Hz
EKF_VARIANCE_PER_S = 0.2  # the variance ratio's rise without a 3D fix
EKF_TRIP_S = 1.0  # over the threshold this long: ekf_check's ten bad iterations
POSITION_MODES = frozenset({Mode.GUIDED, Mode.LOITER, Mode.BRAKE, Mode.RTL, Mode.AUTO})
GCS_ACTIONS = {1: Mode.RTL, 5: Mode.LAND}  # FS_GCS_ENABLE's supported values
BATT_FS_ACTIONS = {0: None, 1: Mode.LAND, 2: Mode.RTL}  # BATT_FS_LOW_ACT: what is supported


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
        self._next_check_s = 0.0

    def heard(self, ap: Autopilot, sysid: int) -> None:
        """A HEARTBEAT from ``sysid`` arrived: the GCS's, if it is MAV_GCS_SYSID."""
        if sysid != int(ap.params.MAV_GCS_SYSID):
            return
        self.gcs_heard_s = ap.time_s
        if self.gcs_active:
            self.gcs_active = False
            ap.messages.append((mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe Cleared"))

    def check(self, ap: Autopilot, time_s: float, fix_type: int) -> None:
        if time_s < self._next_check_s:
            return
        self._next_check_s = time_s + CHECK_EVERY_S
        self._check_battery(ap, time_s)
        self._check_gcs(ap, time_s)
        self._check_ekf(ap, time_s, fix_type)

    def _check_battery(self, ap: Autopilot, time_s: float) -> None:
        """The low-battery failsafe, once: warn, then BATT_FS_LOW_ACT's mode while flying, or
        disarm on the ground."""
        battery = ap.battery
        if battery is None or self.battery_low is not None or not ap.armed:
            self._battery_low_since_s = None  # ArduPilot watches the battery in flight only
            return
        p = ap.params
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
            return
        self.battery_low = (
            f"Battery 1 is low {battery.voltage_v:.2f}V used {battery.consumed_mah:.0f} mAh"
        )
        ap.messages.append((mavlink.MAV_SEVERITY_WARNING, self.battery_low))
        action = BATT_FS_ACTIONS[int(p.BATT_FS_LOW_ACT)]
        if action is None:
            return
        if ap.landed:
            ap.armed = False
        elif ap.mode != Mode.LAND and ap.mode != action:
            ap.failsafe_mode(action)

    def _check_gcs(self, ap: Autopilot, time_s: float) -> None:
        p = ap.params
        if not p.FS_GCS_ENABLE or self.gcs_heard_s is None or self.gcs_active:
            return
        if time_s - self.gcs_heard_s <= p.FS_GCS_TIMEOUT:
            return
        self.gcs_active = True
        if not ap.armed:
            return
        if ap.landed:
            ap.disarm(force=True)
            text = "GCS Failsafe - Disarming"
        elif ap.mode == Mode.LAND:
            text = "GCS Failsafe - Continuing Landing"
        else:
            ap.failsafe_mode(GCS_ACTIONS[int(p.FS_GCS_ENABLE)])
            text = "GCS Failsafe"
        ap.messages.append((mavlink.MAV_SEVERITY_CRITICAL, text))

    def _check_ekf(self, ap: Autopilot, time_s: float, fix_type: int) -> None:
        if fix_type >= GPS_FIX_3D or not ap.armed:
            self._fix_lost_s = None
            self.ekf_variance = 0.0
        elif self._fix_lost_s is None:
            self._fix_lost_s = time_s
        else:
            self.ekf_variance = (time_s - self._fix_lost_s) * EKF_VARIANCE_PER_S
        over = self.ekf_variance >= ap.params.FS_EKF_THRESH
        if not over:
            self.ekf_over_since_s = None
            if self.ekf_active:
                self.ekf_active = False
                ap.messages.append((mavlink.MAV_SEVERITY_CRITICAL, "EKF Failsafe Cleared"))
            return
        if self.ekf_over_since_s is None:
            self.ekf_over_since_s = time_s
            ap.messages.append((mavlink.MAV_SEVERITY_CRITICAL, "EKF variance"))
        if self.ekf_active or time_s - self.ekf_over_since_s < EKF_TRIP_S:
            return
        self.ekf_active = True
        if ap.landed or ap.mode not in POSITION_MODES:
            return
        ap.failsafe_mode(Mode.LAND)
        ap.messages.append((mavlink.MAV_SEVERITY_CRITICAL, "EKF Failsafe: changed to LAND Mode"))

    @property
    def position_ok(self) -> bool:
        """The estimate has a position: the modes that need one may be entered."""
        return not self.ekf_active
