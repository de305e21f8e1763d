"""The autopilot's position estimate against its GPS, as ArduPilot's EKF3 has it: its origin,
and the test of each fix.

EKF3 takes the GPS as its origin EKF_SETTLE_S into a steady 3D fix ("EKF3 IMU0 origin set");
before then it has no position estimate, and arming is refused (arming.py).

Each 3D fix is tested against the estimate (NavEKF3's position innovation test): the squared
horizontal innovation over the gate, EK3_POS_I_GATE standard deviations (hundredths), of its
variance, R from EK3_POSNE_M_NSE for each axis. A fix that passes agrees with the estimate.
One that fails is rejected, and EKF3's ``gps_glitching`` flag is set: ArduCopter says "GPS
Glitch or Compass error", and "Glitch cleared" once a fix passes again. Rejected for
GPS_RETRY_TIME_S, the estimate is reset to the GPS, as EKF3 does when it has no airspeed
sensor; the autopilot moves its position targets with it (ArduCopter's EKF reset handling),
so that the vehicle does not lurch.

The estimate is the airframe's truth plus ``offset_ne_m``, which only a reset changes: what
EKF3 makes of the fixes that pass, its blend of their noise with the IMU, is not modelled.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import GPS_FIX_3D

GPS_RETRY_TIME_S = 7.0  # NavEKF3's gpsRetryTimeNoTAS_ms
EKF_SETTLE_S = 5.0  # a steady 3D fix this long sets the origin
GLITCH_TEXT = "GPS Glitch or Compass error"  # ArduCopter's gpsglitch_check()
CLEARED_TEXT = "Glitch cleared"


class GpsFusion:
    """One autopilot's horizontal position estimate against its GPS (see the module)."""

    def __init__(
        self, gate_hundredths: float, noise_m: float, messages: list[tuple[int, str]]
    ) -> None:
        self.gate_hundredths = gate_hundredths  # EK3_POS_I_GATE
        self.noise_m = noise_m  # EK3_POSNE_M_NSE
        self.messages = messages  # the autopilot's (MAV_SEVERITY, text), for STATUSTEXT
        self.offset_ne_m = (0.0, 0.0)
        self.glitching = False
        self.test_ratio = 0.0  # the last fix's: over 1 fails
        self.last_pass_s: float | None = None
        self.origin_set = False  # the EKF has a position estimate
        self._fix_since_s: float | None = None  # the current run of 3D fixes began then

    def settle(self, time_s: float, fix_type: int) -> None:
        """The origin, EKF_SETTLE_S into a steady 3D fix, and what EKF3 says then; called each
        loop until it is set."""
        if fix_type < GPS_FIX_3D:
            self._fix_since_s = None
            return
        if self._fix_since_s is None:
            self._fix_since_s = time_s
        if time_s - self._fix_since_s >= EKF_SETTLE_S:
            self.origin_set = True
            self.messages.append((mavlink.MAV_SEVERITY_INFO, "EKF3 IMU0 origin set"))
            self.messages.append((mavlink.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS"))

    def fuse(
        self, time_s: float, fix_error_ne_m: tuple[float, float]
    ) -> tuple[float, float] | None:
        """Test a fix ``fix_error_ne_m`` from the truth; returns the step (north, east) of a
        reset to the GPS, None otherwise."""
        on, oe = self.offset_ne_m
        yn, ye = fix_error_ne_m[0] - on, fix_error_ne_m[1] - oe
        gate = max(self.gate_hundredths / 100.0, 1.0)
        self.test_ratio = (yn * yn + ye * ye) / (gate * gate * 2.0 * self.noise_m**2)
        if self.last_pass_s is None or self.test_ratio <= 1.0:
            self.last_pass_s = time_s
            self._glitch(False)
            return None
        if time_s - self.last_pass_s >= GPS_RETRY_TIME_S:
            self.last_pass_s = time_s
            self.test_ratio = 0.0
            self.offset_ne_m = fix_error_ne_m
            self._glitch(False)
            return yn, ye
        self._glitch(True)
        return None

    def _glitch(self, glitching: bool) -> None:
        if glitching != self.glitching:
            self.glitching = glitching
            text = GLITCH_TEXT if glitching else CLEARED_TEXT
            self.messages.append((mavlink.MAV_SEVERITY_CRITICAL, text))
