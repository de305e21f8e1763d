"""ArduCopter's land detector (land_detector.cpp), as this autopilot has it: the throttle at
its floor, no climb and no acceleration, all for LAND_DETECT_S."""

from __future__ import annotations

LAND_DETECT_S = 1.0  # ArduCopter's LAND_DETECTOR_TRIGGER_SEC
LAND_DETECT_ACCEL_MPS2 = 1.0
LAND_DETECT_CLIMB_MPS = 1.0
THROTTLE_FLOOR_MARGIN = 0.01  # the throttle within this of its floor counts as at it


class LandDetector:
    """Whether a descending vehicle has touched down; fed each loop it flies without a
    height target."""

    def __init__(self) -> None:
        self.quiet_since_s: float | None = None  # every condition has held since then

    def reset(self) -> None:
        """A take-off: whatever held before it no longer counts."""
        self.quiet_since_s = None

    def landed(
        self,
        time_s: float,
        throttle: float,
        throttle_floor: float,
        climb_mps: float,
        accel_d_mps2: float,
    ) -> bool:
        """True once, when the conditions have held for LAND_DETECT_S."""
        quiet = (
            throttle <= throttle_floor + THROTTLE_FLOOR_MARGIN
            and abs(climb_mps) < LAND_DETECT_CLIMB_MPS
            and abs(accel_d_mps2) < LAND_DETECT_ACCEL_MPS2
        )
        if not quiet:
            self.quiet_since_s = None
            return False
        if self.quiet_since_s is None:
            self.quiet_since_s = time_s
        if time_s - self.quiet_since_s < LAND_DETECT_S:
            return False
        self.quiet_since_s = None
        return True
