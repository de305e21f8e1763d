"""The slave companion computer: relays the master's checked commands, runs no inference."""

import mav_common  # noqa: F401  (first: it keeps the math libraries to one thread)
