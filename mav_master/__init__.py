"""The master companion computer: estimates both drones, decides for the pair, commands both."""

import flightsim  # noqa: F401  (first: it keeps the math libraries to one thread)
