"""Writing tlogs: each record is an 8-byte big-endian microsecond timestamp and one frame."""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from mav_common.errors import ConfigError


def wall_clock_us() -> int:
    return int(time.time() * 1e6)


class TlogWriter:
    """Appends frames to a tlog, stamped by ``clock_us`` (the wall clock by default)."""

    def __init__(self, path: Path, clock_us: Callable[[], int] = wall_clock_us) -> None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: BinaryIO = open(path, "wb")  # noqa: SIM115 (closed by close())
        except OSError as exc:
            raise ConfigError(f"cannot write the tlog {path}: {exc.strerror}") from None
        self._clock_us = clock_us

    def write(self, frame: bytes) -> None:
        self._fh.write(struct.pack(">Q", self._clock_us()) + frame)

    def close(self) -> None:
        self._fh.close()


def companion_tlogs(folder: Path | None, role: str) -> dict[str, TlogWriter]:
    """A companion's two logs, ``ROLE-autopilot.tlog`` and ``ROLE-radio.tlog`` in ``folder``
    (none without a folder), keyed by link."""
    if folder is None:
        return {}
    return {link: TlogWriter(folder / f"{role}-{link}.tlog") for link in ("autopilot", "radio")}
