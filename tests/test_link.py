"""The radio link's key files, the reasons a signed link refuses a frame, and reading two
links in turn."""

from __future__ import annotations

import hashlib
import select
import socket

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.errors import ConfigError
from mav_common.protocol import READ_ROUNDS, read_in_turn
from mav_common.signed_link import load_key, rejection_reason

HEX = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"


def test_a_key_file_of_64_hex_characters_is_the_key(tmp_path) -> None:
    path = tmp_path / "k"
    path.write_text(HEX + "\n")
    assert load_key(path) == bytes.fromhex(HEX)


def test_a_passphrase_becomes_its_sha256_as_mavproxy_does(tmp_path) -> None:
    path = tmp_path / "k"
    path.write_text("correct horse battery staple\n")
    assert load_key(path) == hashlib.sha256(b"correct horse battery staple").digest()


@pytest.mark.parametrize("content", ["", "   \n"])
def test_an_empty_key_file_is_refused(tmp_path, content: str) -> None:
    path = tmp_path / "k"
    path.write_text(content)
    with pytest.raises(ConfigError, match="is empty"):
        load_key(path)


def test_a_missing_key_file_is_named(tmp_path) -> None:
    with pytest.raises(ConfigError, match="cannot read the key file"):
        load_key(tmp_path / "nope")


def _frame(key: bytes | None) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 1000
    return mav.heartbeat_encode(18, 8, 0, 0, 0).pack(mav)


def test_rejection_reasons() -> None:
    key = bytes.fromhex(HEX)
    assert rejection_reason(_frame(None), key) == "unsigned"
    assert rejection_reason(_frame(bytes(32)), key) == "wrong key"
    assert rejection_reason(_frame(key), key) == "replayed or stale timestamp"


def test_a_busy_link_does_not_keep_a_quiet_one_unread() -> None:
    """Two real UDP links, one with 300 frames waiting and one with a single frame: the single
    frame is read in the first round, and one call reads at most READ_ROUNDS from each."""
    busy, quiet = (mavutil.mavlink_connection("udpin:127.0.0.1:0") for _ in range(2))
    try:
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(300):
            out.sendto(_frame(None), busy.port.getsockname())
        out.sendto(_frame(None), quiet.port.getsockname())
        # Sent in order on loopback: once the last has come, so have all before it.
        assert select.select([quiet.fd], [], [], 5.0)[0]
        read = [index for index, _ in read_in_turn((busy.recv_msg, quiet.recv_msg))]
        assert read.index(1) <= 1 and read.count(1) == 1
        assert read.count(0) == READ_ROUNDS
        assert len([m for _, m in read_in_turn((busy.recv_msg,))]) == READ_ROUNDS
        out.close()
    finally:
        busy.close()
        quiet.close()
