"""Where a companion's CPU time goes: process time by named part, for its stats."""

from __future__ import annotations

import contextlib
import time
from collections import Counter
from collections.abc import Callable
from typing import Any


class CpuAccount:
    """Process CPU seconds by part, each part's own: a part timed inside another (a
    signature check inside parsing) is taken out of the outer one. What no part claims is
    ``other`` (the loop, the mission's logic)."""

    def __init__(self) -> None:
        self.seconds: Counter[str] = Counter()
        self.calls: Counter[str] = Counter()
        self._started = time.process_time()
        self._open: list[list[float]] = [[0.0, 0.0]]  # per open part: its start, its inner parts'
        self._parts: dict[str, _Part] = {}

    def part(self, name: str) -> _Part:
        """``with account.part(name):`` counts the CPU time of the block as ``name``'s."""
        part = self._parts.get(name)
        if part is None:
            part = self._parts[name] = _Part(self, name)
        return part

    def timed(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn``, its every call counted as part ``name``."""

        def counted(*args: Any, **kwargs: Any) -> Any:
            with self.part(name):
                return fn(*args, **kwargs)

        return counted

    def as_dict(self, span_s: float | None) -> dict[str, object]:
        """Seconds by part since the account opened, and (``span_s``: the seconds of
        simulated or real time it covers) CPU seconds per second, in per cent of one core."""
        total = time.process_time() - self._started
        parts = {**self.seconds, "other": total - sum(self.seconds.values())}
        out: dict[str, object] = {
            "cpu_s": total,
            "parts_s": parts,
            "calls": dict(self.calls),
            "span_s": span_s,
        }
        if span_s:
            out["core_percent"] = 100.0 * total / span_s
            out["parts_core_percent"] = {k: 100.0 * v / span_s for k, v in parts.items()}
        return out


class _Part:
    """One named part's context manager, kept by its account and reused: a class, not a
    generator, since it wraps every message a companion handles."""

    __slots__ = ("_account", "_name")

    def __init__(self, account: CpuAccount, name: str) -> None:
        self._account = account
        self._name = name

    def __enter__(self) -> None:
        self._account._open.append([time.process_time(), 0.0])

    def __exit__(self, *exc_info: object) -> None:
        account = self._account
        start_s, inner_s = account._open.pop()
        took_s = time.process_time() - start_s
        account.seconds[self._name] += took_s - inner_s
        account.calls[self._name] += 1
        account._open[-1][1] += took_s


class Uncounted:
    """An account that counts nothing, for a loop whose CPU no one reads (training's)."""

    _nothing = contextlib.nullcontext()

    def part(self, name: str) -> contextlib.nullcontext[None]:
        return self._nothing
