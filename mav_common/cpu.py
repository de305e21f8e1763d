"""Where a companion's CPU time goes: process time by named part, for its stats."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


class CpuAccount:
    """Process CPU seconds by part, each part's own: a part timed inside another (a
    signature check inside parsing) is taken out of the outer one. What no part claims is
    ``other`` (the loop, the mission's logic)."""

    def __init__(self) -> None:
        self.seconds: Counter[str] = Counter()
        self.calls: Counter[str] = Counter()
        self._started = time.process_time()
        self._inner_s = [0.0]  # per open part: the time its inner parts took

    @contextmanager
    def part(self, name: str) -> Iterator[None]:
        start = time.process_time()
        self._inner_s.append(0.0)
        try:
            yield
        finally:
            took = time.process_time() - start
            inner = self._inner_s.pop()
            self.seconds[name] += took - inner
            self.calls[name] += 1
            self._inner_s[-1] += took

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
