"""Which policy flies: a name on the command line, as the policy it names."""

from __future__ import annotations

from pathlib import Path

from mav_master.policy.policies import Policy, ScriptedPolicy
from mav_master.policy.policy_file import LearnedPolicy

SCRIPTED = "scripted"
DEFAULT = "default"  # the shipped policy, trained over varied worlds (train --randomize)
SHIPPED_POLICY = Path(__file__).resolve().parent / "default.npz"  # its flight form


def load_policy(name: str, frame: str) -> Policy:
    """'scripted', 'default' (the shipped policy) or the path of a policy file, for a state
    built in ``frame`` (a policy file trained in another is refused).

    A policy file flies in its flight form (policy_file.py), with numpy alone.
    """
    if name == SCRIPTED:
        return ScriptedPolicy()
    return LearnedPolicy(SHIPPED_POLICY if name == DEFAULT else Path(name), frame)
