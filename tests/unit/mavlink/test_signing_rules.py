"""Signing as the MAVLink spec defines it, the replay rule, and the key file check (pure)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from companion.config import AgentConfig
from sim_vehicle_stub.cli import build_parser, config_from_args, main
from swarmcore.errors import ConfigError
from swarmcore.mavlink import (
    ReplayTable,
    VerifyingCodec,
    read_signing_key_file,
    signature_ok,
    signing_timestamp_now,
)
from swarmcore.mavlink.signing import NEW_STREAM_MAX_LAG
from tests.unit.mavlink.frames import KEY, TIMESTAMP_NEAR_MAX, Sender, with_timestamp


def test_signature_is_the_spec_sha256_of_key_header_payload_crc_link_id_and_timestamp() -> None:
    frame = Sender(link_id=7).arm()
    payload_len = frame[1]
    header, payload = frame[:10], frame[10:10 + payload_len]
    end = 10 + payload_len
    crc, link_id, timestamp = frame[end:end + 2], frame[end + 2:end + 3], frame[end + 3:end + 9]
    assert link_id == bytes([7]) and len(frame) == 10 + payload_len + 2 + 13
    spec = hashlib.sha256(KEY + header + payload + crc + link_id + timestamp).digest()[:6]
    assert frame[-6:] == spec
    assert signature_ok(KEY, frame)
    assert not signature_ok(bytes(32), frame)
    assert not signature_ok(KEY, with_timestamp(frame, TIMESTAMP_NEAR_MAX))
    flipped = bytearray(frame)
    flipped[12] ^= 0x01  # one payload bit
    assert not signature_ok(KEY, bytes(flipped))
    assert not signature_ok(KEY, frame[:12])


def test_replay_table_known_stream_must_grow_new_stream_at_most_a_minute_behind() -> None:
    table = ReplayTable()
    now = 10**12
    gcs, autopilot = (0, 255, 190), (0, 1, 1)
    assert table.accept(gcs, now, now)
    assert not table.accept(gcs, now, now)  # the same frame again
    assert not table.accept(gcs, now - 1, now)
    assert table.accept(gcs, now + 1, now)
    assert table.newest(gcs) == now + 1
    # streams are independent; a new one may lag by up to a minute, not more
    assert table.accept(autopilot, now - NEW_STREAM_MAX_LAG, now)
    assert not table.accept((1, 1, 1), now - NEW_STREAM_MAX_LAG - 1, now)
    assert table.newest((1, 1, 1)) is None  # a refused frame is not remembered
    assert table.replays_refused == 3


def test_verifying_codec_stores_a_timestamp_only_after_the_signature_checks() -> None:
    table = ReplayTable()
    receivers = [VerifyingCodec(1, 1, table) for _ in range(2)]  # two source ports, one link
    for codec in receivers:
        codec.signing.secret_key = KEY
        codec.signing.timestamp = signing_timestamp_now()
        codec.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
    gcs = Sender()
    first = gcs.arm()
    forged = with_timestamp(gcs.arm(), TIMESTAMP_NEAR_MAX)
    assert receivers[0].parse_buffer(forged)[0].get_type() == "BAD_DATA"
    assert table.newest((0, 255, 190)) is None
    assert receivers[0].parse_buffer(first)[0].get_type() == "COMMAND_LONG"
    assert receivers[1].parse_buffer(first)[0].get_type() == "BAD_DATA"  # replayed elsewhere
    assert receivers[1].parse_buffer(gcs.arm())[0].get_type() == "COMMAND_LONG"


def _key_file(tmp_path: Path, mode: int, text: str = "ab" * 32) -> Path:
    path = tmp_path / "mavlink.key"
    path.write_text(text + "\n")
    os.chmod(path, mode)
    return path


@pytest.mark.parametrize("mode", [0o600, 0o400])
def test_key_file_private_is_read(tmp_path: Path, mode: int) -> None:
    assert read_signing_key_file(_key_file(tmp_path, mode)) == bytes.fromhex("ab" * 32)


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o620])
def test_key_file_open_to_group_or_others_is_refused(tmp_path: Path, mode: int) -> None:
    path = _key_file(tmp_path, mode)
    with pytest.raises(ConfigError) as info:
        read_signing_key_file(path)
    message = str(info.value)
    assert f"{mode:04o}" in message and f"chmod 600 {path}" in message and "\n" not in message


def test_key_file_missing_or_malformed_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read signing key"):
        read_signing_key_file(tmp_path / "absent.key")
    with pytest.raises(ConfigError, match="64 hex digits"):
        read_signing_key_file(_key_file(tmp_path, 0o600, "abcd"))
    with pytest.raises(ConfigError, match="not a regular file"):
        read_signing_key_file(tmp_path)


def test_companion_config_refuses_a_world_readable_key(tmp_path: Path) -> None:
    config = AgentConfig(sysid=1, link="udpin:127.0.0.1:14540",  # type: ignore[arg-type]
                         signing_key_file=_key_file(tmp_path, 0o644))
    with pytest.raises(ConfigError, match="chmod 600"):
        config.signing_key()
    os.chmod(tmp_path / "mavlink.key", 0o600)
    assert config.signing_key() == bytes.fromhex("ab" * 32)


def test_stub_reads_a_private_key_file_and_refuses_an_open_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _key_file(tmp_path, 0o600)
    _, options = config_from_args(build_parser().parse_args(["--signing-key-file", str(path)]))
    assert options.signing_key == bytes.fromhex("ab" * 32)
    os.chmod(path, 0o644)
    assert main(["--signing-key-file", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"chmod 600 {path}" in err
    with pytest.raises(SystemExit):  # one key source only
        build_parser().parse_args(["--signing-key-file", str(path), "--signing-key", "00" * 32])
