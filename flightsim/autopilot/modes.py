"""The Copter modes this autopilot flies, and what each asks of the vehicle, as ArduCopter's
modes say of themselves (mode.h)."""

from __future__ import annotations

from mav_common.protocol import Mode

SUPPORTED_MODES = frozenset(
    {Mode.STABILIZE, Mode.GUIDED, Mode.LOITER, Mode.LAND, Mode.BRAKE, Mode.RTL, Mode.AUTO}
)
ARMABLE_MODES = frozenset({Mode.STABILIZE, Mode.GUIDED, Mode.LOITER})
LANDING_MODES = frozenset({Mode.LAND, Mode.RTL, Mode.AUTO})  # these disarm on touching down
LEG_MODES = frozenset({Mode.RTL, Mode.AUTO})  # these fly navigation.py's legs
# requires_GPS(): entered only with a position estimate, and left by the EKF failsafe. LAND
# is not among them: it lands without a position too.
NEEDS_POSITION = frozenset({Mode.GUIDED, Mode.LOITER, Mode.BRAKE, Mode.RTL, Mode.AUTO})
# The modes that hold or fly a position (SYS_STATUS's position-control bits): LAND as well,
# which holds its north and east while it descends.
CONTROLS_POSITION = NEEDS_POSITION | {Mode.LAND}
