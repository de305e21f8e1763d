"""The companions' MAVLink links: MAVLink 2 connections, the signing key, refused frames.

The slave enforces the radio link's signing and the master uses the same key and link rules,
so both import this module.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from pymavlink import mavutil

from mav_common.errors import ConfigError, UserError

KEY_BYTES = 32
SIGNED_FLAG = 0x01  # MAVLINK_IFLAG_SIGNED in a MAVLink 2 header's incompat_flags


def load_key(path: Path) -> bytes:
    """A key file holds the 32 bytes as 64 hex characters, or a passphrase, which is turned
    into the key with SHA-256 as MAVProxy's ``signing setup`` does."""
    try:
        text = Path(path).read_text().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the key file {path}: {exc}") from None
    if not text:
        raise ConfigError(f"the key file {path} is empty")
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode()).digest()


def rejection_reason(frame: bytes, key: bytes) -> str:
    """Why pymavlink refused a frame's signature: unsigned, wrong key, or an old timestamp."""
    if len(frame) < 10 or frame[0] != 0xFD or not frame[2] & SIGNED_FLAG:
        return "unsigned"
    h = hashlib.sha256()
    h.update(key)
    h.update(frame[:-6])
    if h.digest()[:6] != frame[-6:]:
        return "wrong key"
    return "replayed or stale timestamp"


def open_link(url: str, sysid: int, compid: int, what: str) -> mavutil.mavfile:
    """A pymavlink connection that speaks MAVLink 2 from its first frame (signing needs it)."""
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("ardupilotmega")
    try:
        return mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
    except OSError as exc:
        raise UserError(f"cannot open the {what} link {url}: {exc.strerror or exc}") from None
