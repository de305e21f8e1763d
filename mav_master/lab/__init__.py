"""The lab: where the master's policy is learnt and studied, never flown.

The Gymnasium env (``MasterSlaveCarry-v0``, ``env.py``) flies the companion's own mission code
in the lockstep world over an in-process bus (``sim_bus.py``); Double DQN (``ddqn.py``) learns
in it as the master or as two independent agents (``learners.py``), with Table I's reward
(``reward.py``), in ``train.py``; ``evaluate.py``, ``eval_plot.py``, ``compare.py`` and
``sb3_baseline.py`` measure and compare; ``export.py`` writes a trained policy's flight form.
The lab imports the companion (``mav_master``), torch and the simulator; the companion never
imports the lab.
"""
