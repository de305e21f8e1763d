"""The ArduCopter-compatible autopilot of each drone: its modes, controllers, navigation, EKF
origin, arming checks, land detector and failsafes. Imports flightsim.config and
flightsim.physics.
"""
