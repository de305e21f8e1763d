"""A forgiving tlog reader, on pymavlink's own (``mavutil.mavlogfile``).

A tlog record is an 8-byte big-endian microsecond timestamp and one MAVLink 1 or 2 frame.
pymavlink checks each frame's CRC, scans past garbage to the next plausible timestamp, and
reports what is no frame as BAD_DATA, which is counted here and skipped; a tail cut short in a
frame ends the log and marks it truncated.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.errors import UserError


@dataclass
class TlogContents:
    records: list[tuple[float, mavlink.MAVLink_message]] = field(default_factory=list)  # (s, msg)
    bad_frames: int = 0
    truncated: bool = False

    @property
    def frames(self) -> int:
        return len(self.records)

    def message_ids(self) -> set[int]:
        return {msg.get_msgId() for _, msg in self.records}

    def decode(self, wanted: Iterable[int]) -> list[tuple[float, mavlink.MAVLink_message]]:
        """The messages with an id in ``wanted``, with their stamps (s)."""
        wanted = frozenset(wanted)
        return [(stamp_s, msg) for stamp_s, msg in self.records if msg.get_msgId() in wanted]


def read_tlog(path: Path) -> TlogContents:
    """Every frame of ``path`` that passes its CRC, stamped; the rest counted."""
    try:
        log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    out = TlogContents()
    try:
        while (msg := log.recv_msg()) is not None:
            if msg.get_type() == "BAD_DATA":
                out.bad_frames += 1
            else:
                out.records.append((msg._timestamp, msg))
        if log.mav.buf_len() > 0:  # a frame begun and never finished
            out.truncated = True
            out.bad_frames += 1
    finally:
        log.close()
    return out
