"""Python source that makes named top-level packages unimportable, as on a companion computer
that lacks them: run before anything else in a fresh interpreter."""

from __future__ import annotations

_SOURCE = """
import importlib.abc, sys
class _Absent(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _Absent())
"""


def blocker(blocked: tuple[str, ...]) -> str:
    return _SOURCE.format(blocked=set(blocked))
