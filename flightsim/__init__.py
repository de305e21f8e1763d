"""The simulated world: two JSBSim F450s carrying one object, each behind its own autopilot."""

import mav_common  # noqa: F401  (first: it keeps the math libraries to one thread)
from flightsim import kernel

kernel.choose()
