"""The radio link's key files and the reasons a signed link refuses a frame."""

from __future__ import annotations

import hashlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.errors import ConfigError
from mav_common.radio import load_key, rejection_reason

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
