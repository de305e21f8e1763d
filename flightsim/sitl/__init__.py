"""The SITL process: the vehicles on their ports, the link server and client, the pacing of the
world by its clients, and ArduPilot's JSON physics bridge. Imports the MAVLink face and the
world.
"""
