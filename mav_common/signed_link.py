"""The companions' MAVLink links: MAVLink 2 connections, the signing key, refused frames.

Both ends of the radio link sign what they send with the shared key and refuse what is not
signed with it: the master's commands down, the slave's forwarded telemetry up. MAVLink 2
signing is per link, so the slave signs its drone's telemetry again on the radio link, keeping
the autopilot's ids and sequence numbers. The links from each companion to its own flight
controller stay unsigned, as a stock ArduCopter expects.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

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


def refusal(bad: mavlink.MAVLink_bad_data, key: bytes) -> str:
    """Why a frame that pymavlink returned as BAD_DATA on a signed link was refused."""
    if "signature" in getattr(bad, "reason", ""):
        return rejection_reason(bytes(bad.data), key)
    return "bad frame"


def signed_forward(link: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    """``msg`` packed again on ``link`` (set up to sign), as its sender sent it: with the
    sender's sysid, compid and sequence number, and ``link``'s signature."""
    own = link.srcSystem, link.srcComponent, link.seq
    link.srcSystem, link.srcComponent, link.seq = (
        msg.get_srcSystem(),
        msg.get_srcComponent(),
        msg.get_seq(),
    )
    try:
        return bytes(msg.pack(link))
    finally:
        link.srcSystem, link.srcComponent, link.seq = own


def open_link(url: str, sysid: int, compid: int, what: str) -> mavutil.mavfile:
    """A pymavlink connection that speaks MAVLink 2 from its first frame (signing needs it).
    A TCP connection closed at the other end raises ConnectionError as it is read."""
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("ardupilotmega")
    try:
        link = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
    except OSError as exc:
        raise UserError(f"cannot open the {what} link {url}: {exc.strerror or exc}") from None
    if isinstance(link, mavutil.mavtcp):
        # pymavlink prints a line and reads on at a closed TCP connection: it is an error.
        def closed() -> None:
            raise ConnectionError(f"the {what} link {url} was closed at the other end")

        link.handle_eof = link.handle_disconnect = closed
    return link
