"""Each vehicle's MAVLink face, as ArduCopter's: its streams, parameter and mission protocols,
setpoints and the messages it accepts. Imports the world.
"""
