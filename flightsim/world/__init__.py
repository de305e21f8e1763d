"""The world: two drones and the object on one clock, its truth log, the drawn scenarios and the
scripted flights. Imports the autopilot and the physics.
"""
