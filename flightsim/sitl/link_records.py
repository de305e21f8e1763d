"""The records the SITL's physics process and its link process (link.py) speak over their
Unix socket pair: marshal dumps, each after its length, and the shapes of what they carry."""

from __future__ import annotations

import marshal
import struct

ALL_CLIENTS = -1  # a message for every TCP client and the UDP port: a stream
_LENGTH = struct.Struct("<I")

# A message to send: (simulated time s, vehicle index, client id or ALL_CLIENTS, msg id, args)
Outgoing = tuple[float, int, int, int, tuple]
# What a client sent, frame by frame: (the bytes, None) for a frame, or (the bytes, reason)
# for data that is no frame, as pymavlink's parser reports it.
Heard = tuple[bytes, str | None]


def record(obj: object) -> bytes:
    data = marshal.dumps(obj)
    return _LENGTH.pack(len(data)) + data


class Records:
    """Splits the bytes of a socket-pair stream into the records ``record`` made."""

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list:
        buffer = self._buffer
        buffer += data
        out, start = [], 0
        while len(buffer) - start >= _LENGTH.size:
            (size,) = _LENGTH.unpack_from(buffer, start)
            end = start + _LENGTH.size + size
            if end > len(buffer):
                break
            out.append(marshal.loads(buffer[start + _LENGTH.size : end]))
            start = end
        del buffer[:start]
        return out
