"""The master's links: the mirror of both drones over MAVLink, the commands it sends and their
acknowledgements, the stream rates it asks for and the sockets it speaks through.
"""
