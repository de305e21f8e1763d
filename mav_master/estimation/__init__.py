"""The master's estimates: each drone's EKF state, the object's load on each, and the pair's
geometry. Imports mav_master.config alone.
"""
