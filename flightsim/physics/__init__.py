"""The bodies and what touches them: the F450 in JSBSim, the hanging object and its tethers, the
ground contacts, the sensors and the battery. Imports flightsim.config alone.
"""
