"""The world's configuration: params/world.toml, the copter's ArduCopter parameters and the SIM_*
parameters. Imports nothing of flightsim's.
"""
