"""The decision: the paper's actions, the learned policy in its flight form (numpy) with the
shipped file beside it, and the scripted policies.
"""
