"""The master companion computer: estimates both drones, decides for the pair, commands both."""

import mav_common  # noqa: F401  (first: it keeps the math libraries to one thread)
