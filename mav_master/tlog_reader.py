"""A fast, forgiving tlog reader: every frame's CRC is checked, only the wanted ones decoded.

A tlog record is an 8-byte big-endian microsecond timestamp and one MAVLink 1 or 2 frame. A
frame that fails its CRC, or garbage between records, is counted and skipped by scanning on to
the next plausible record; a truncated tail ends the log. Reading only splits the log into
frames; ``decode`` then turns the frames the caller wants into pymavlink messages.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.errors import UserError

_TS = struct.Struct(">Q")
_MAX_STAMP_JUMP_US = 86_400 * 1_000_000  # a timestamp this far from the last one is garbage


@dataclass
class TlogContents:
    records: list[tuple[float, int, bytes]] = field(default_factory=list)  # (s, msg id, frame)
    bad_frames: int = 0
    truncated: bool = False

    @property
    def frames(self) -> int:
        return len(self.records)

    def message_ids(self) -> set[int]:
        return {msg_id for _, msg_id, _ in self.records}

    def decode(self, wanted: Iterable[int]) -> list[tuple[float, mavlink.MAVLink_message]]:
        """The frames with a message id in ``wanted``, decoded, with their stamps (s)."""
        wanted = frozenset(wanted)
        decoder = mavlink.MAVLink(None)
        out = []
        for stamp_s, msg_id, frame in self.records:
            if msg_id in wanted:
                try:
                    out.append((stamp_s, decoder.decode(bytearray(frame))))
                except mavlink.MAVError:
                    self.bad_frames += 1
        return out


def _frame_length(data: bytes, at: int) -> tuple[int, int] | None:
    """(frame length, message id) of the frame starting at ``at``, or None if none starts."""
    stx = data[at]
    if stx == mavlink.PROTOCOL_MARKER_V2 and at + 10 <= len(data):
        signed = data[at + 2] & mavlink.MAVLINK_IFLAG_SIGNED
        msg_id = data[at + 7] | data[at + 8] << 8 | data[at + 9] << 16
        return data[at + 1] + 12 + (13 if signed else 0), msg_id
    if stx == mavlink.PROTOCOL_MARKER_V1 and at + 6 <= len(data):
        return data[at + 1] + 8, data[at + 5]
    return None


def _crc_ok(frame: bytes, msg_id: int) -> bool:
    msg_type = mavlink.mavlink_map.get(msg_id)
    if msg_type is None:
        return True  # an unknown message: its CRC cannot be checked, and it is not wanted
    header = 10 if frame[0] == mavlink.PROTOCOL_MARKER_V2 else 6
    payload_end = header + frame[1]
    crc = mavlink.x25crc(frame[1:payload_end])
    crc.accumulate(struct.pack("B", msg_type.crc_extra))
    return crc.crc == frame[payload_end] | frame[payload_end + 1] << 8


def read_tlog(path: Path) -> TlogContents:
    """Split ``path`` into frames, each checked against its CRC."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    out = TlogContents()
    pos, last_us, end = 0, None, len(data)
    while pos + 8 < end:
        (stamp_us,) = _TS.unpack_from(data, pos)
        found = _frame_length(data, pos + 8)
        plausible = last_us is None or abs(stamp_us - last_us) < _MAX_STAMP_JUMP_US
        if found is None or not plausible:
            out.bad_frames += 1
            pos = _resync(data, pos + 1, last_us)
            continue
        length, msg_id = found
        if pos + 8 + length > end:
            out.truncated = True
            out.bad_frames += 1
            break
        frame = data[pos + 8 : pos + 8 + length]
        if not _crc_ok(frame, msg_id):
            out.bad_frames += 1
            pos = _resync(data, pos + 1, last_us)
            continue
        last_us = stamp_us
        out.records.append((stamp_us / 1e6, msg_id, frame))
        pos += 8 + length
    return out


def _resync(data: bytes, pos: int, last_us: int | None) -> int:
    """The next position that looks like a record: a plausible stamp before a start byte."""
    end = len(data)
    while pos + 8 < end:
        if data[pos + 8] in (mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1):
            (stamp_us,) = _TS.unpack_from(data, pos)
            if last_us is None or abs(stamp_us - last_us) < _MAX_STAMP_JUMP_US:
                return pos
        pos += 1
    return end
