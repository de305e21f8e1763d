"""The tools that run the whole stack on one machine: ``mav-master session`` starts the SITL,
the slave and the master as three processes (``session.py``), and makes the faults a session
is asked for (``session_faults.py``). Neither flies on a drone.
"""
