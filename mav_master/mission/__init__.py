"""The mission: the pre-take-off checks and the flight's sequencing, the watches over it, the
pair's descent and failsafe, the formation and the mission's record.
"""
