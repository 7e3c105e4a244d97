"""MAVLink 2 message signing: keys, the outgoing timestamp, and which messages pass unsigned.

A signed frame carries a 13-byte trailer: link id, a 48-bit timestamp in units of 10 µs since
2015-01-01 00:00 UTC, and the first 6 bytes of SHA-256(key + frame). Timestamps must grow per
(link id, system id, component id); receivers reject a timestamp that does not. The key is 32 bytes,
written as 64 hex digits on command lines.

Allow-lists of messages accepted *unsigned* on a link that requires signing, as the autopilots do
it (so that a radio or a GCS that has not yet been given the key can still be seen):

- `ARDUPILOT_UNSIGNED_ALLOWED`: RADIO_STATUS and RADIO (ArduPilot's `accept_unsigned_callback`).
- `PX4_UNSIGNED_ALLOWED`: HEARTBEAT and RADIO_STATUS (modelled on PX4's sign control, which lets
  a few link-keeping messages through; the stub uses this for its PX4 personality).

An empty allow-list (the transport's default) rejects every unsigned frame.

Checking a signed frame (`VerifyingCodec.check_signature`, used by every codec of a transport):
first the signature, the first 6 bytes of SHA-256(key + header + payload + CRC + link id +
timestamp), compared in constant time; only then the timestamp, against one `ReplayTable` per link
(not per UDP source): a known stream (link id, system id, component id) must grow, a new stream
may be at most one minute behind the local clock. pymavlink's own check stores the timestamp
before it checks the signature (one forged frame with a timestamp near 2^48 blocks the stream)
and keeps one table per codec (a frame replayed from another port is a new stream): both replaced.

Key files (`read_signing_key_file`): 64 hex digits, refused when group or others have any access.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path

from swarmcore.errors import ConfigError
from swarmcore.mavlink.codec import mavlink2

SIGNING_KEY_LEN_BYTES = 32
_EPOCH_2015_UNIX_S = 1420070400.0
_TIMESTAMP_MAX = (1 << 48) - 1
SIGNATURE_LEN_BYTES = 6
SIGNATURE_BLOCK_LEN_BYTES = 13  # link id (1), timestamp (6), signature (6)
# A stream not heard before may start at most this far behind the local timestamp (the MAVLink
# spec's one minute, in 10 µs units).
NEW_STREAM_MAX_LAG = 60 * 100_000
_KEY_FILE_MAX_BYTES = 4096

PX4_UNSIGNED_ALLOWED: frozenset[int] = frozenset(
    {mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_RADIO_STATUS}
)
ARDUPILOT_UNSIGNED_ALLOWED: frozenset[int] = frozenset(
    {mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO}
)


def parse_signing_key(text: str) -> bytes:
    """A 32-byte signing key from 64 hex digits; ConfigError says what is wrong in one line."""
    cleaned = text.strip()
    try:
        key = bytes.fromhex(cleaned)
    except ValueError:
        raise ConfigError("signing key must be hex digits (64 of them, a 32-byte key)") from None
    if len(key) != SIGNING_KEY_LEN_BYTES:
        raise ConfigError(
            f"signing key must be {SIGNING_KEY_LEN_BYTES} bytes (64 hex digits), got {len(key)}"
        )
    return key


def read_signing_key_file(path: Path) -> bytes:
    """The key in `path` (64 hex digits); ConfigError (one line) when unreadable, malformed, or
    open to group or others (the error says `chmod 600 PATH`)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        raise ConfigError(f"cannot read signing key {path}: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise ConfigError(f"signing key {path} is not a regular file")
        if mode & 0o077:
            raise ConfigError(
                f"signing key {path} has mode {stat.S_IMODE(mode):04o}, open to group or others: "
                f"chmod 600 {path}"
            )
        data = os.read(fd, _KEY_FILE_MAX_BYTES + 1)
    finally:
        os.close(fd)
    if len(data) > _KEY_FILE_MAX_BYTES:
        raise ConfigError(f"signing key {path} is over {_KEY_FILE_MAX_BYTES} bytes: not a key file")
    try:
        return parse_signing_key(data.decode("ascii"))
    except (ConfigError, UnicodeDecodeError) as exc:
        raise ConfigError(f"signing key {path}: {exc}") from None


def signing_timestamp_now() -> int:
    """The current MAVLink signing timestamp: 10 µs units since 2015-01-01 UTC (wall time)."""
    return min(_TIMESTAMP_MAX, int((time.time() - _EPOCH_2015_UNIX_S) * 100_000))


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """How a transport signs and checks frames.

    key: the 32-byte secret shared by both ends.
    link_id: this end's link id, put into every outgoing signature.
    sign_outgoing: sign every frame this transport sends.
    require_signed: drop inbound frames that are unsigned or wrongly signed (except `allow_unsigned`
        message ids, which pass when unsigned). When False, inbound frames are not checked at all.
    allow_unsigned: message ids accepted unsigned although signing is required.
    """

    key: bytes
    link_id: int = 0
    sign_outgoing: bool = True
    require_signed: bool = True
    allow_unsigned: frozenset[int] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if len(self.key) != SIGNING_KEY_LEN_BYTES:
            raise ConfigError(f"signing key must be {SIGNING_KEY_LEN_BYTES} bytes")
        if not 0 <= self.link_id <= 255:
            raise ConfigError(f"signing link id {self.link_id} is outside 0..255")


class SigningClock:
    """Outgoing signing timestamps shared by every codec of one transport: strictly increasing."""

    def __init__(self) -> None:
        self._last = 0

    def next_timestamp(self, codec_timestamp: int) -> int:
        """The timestamp to sign the next frame with, never below the wall clock or the past."""
        value = max(signing_timestamp_now(), self._last + 1, codec_timestamp)
        self._last = value
        return value


def signature_of(key: bytes, signed_part: bytes | bytearray) -> bytes:
    """The 6-byte MAVLink 2 signature of a frame's bytes up to and including its timestamp."""
    return hashlib.sha256(key + bytes(signed_part)).digest()[:SIGNATURE_LEN_BYTES]


def signature_ok(key: bytes, frame: bytes | bytearray) -> bool:
    """True if `frame` (a whole signed MAVLink 2 frame) carries the right signature for `key`."""
    if len(frame) <= SIGNATURE_BLOCK_LEN_BYTES:
        return False
    expected = signature_of(key, frame[:-SIGNATURE_LEN_BYTES])
    return hmac.compare_digest(expected, bytes(frame[-SIGNATURE_LEN_BYTES:]))


def frame_timestamp(frame: bytes | bytearray) -> int:
    """The 48-bit signing timestamp of a signed frame."""
    return int.from_bytes(frame[-12:-6], "little")


StreamKey = tuple[int, int, int]  # (link id, system id, component id)


class ReplayTable:
    """The newest accepted timestamp of every signing stream of one link (all its peers).

    Fed only frames whose signature was checked (an entry is proof that a key holder sent it)
    and the frames this end signed itself (`note_sent`: its own frames reflected back are
    replays, not a "new stream").
    """

    def __init__(self) -> None:
        self._newest: dict[StreamKey, int] = {}
        self.replays_refused = 0

    def accept(self, stream: StreamKey, timestamp: int, local_timestamp: int) -> bool:
        """True (and remembered) if `timestamp` is new for `stream`; False for a replay."""
        newest = self._newest.get(stream)
        if newest is not None:
            fresh = timestamp > newest
        else:
            fresh = timestamp + NEW_STREAM_MAX_LAG >= local_timestamp
        if not fresh:
            self.replays_refused += 1
            return False
        self._newest[stream] = timestamp
        return True

    def note_sent(self, stream: StreamKey, timestamp: int) -> None:
        """Remember a frame this end signed: the same frame reflected back is then a replay."""
        self._newest[stream] = max(timestamp, self._newest.get(stream, timestamp))

    def newest(self, stream: StreamKey) -> int | None:
        return self._newest.get(stream)


class VerifyingCodec(mavlink2.MAVLink):
    """pymavlink's codec with the signature checked before the timestamp, against a shared
    `ReplayTable` (pymavlink calls `check_signature` for every signed frame once the key is set)."""

    def __init__(self, system_id: int, component_id: int, replay: ReplayTable) -> None:
        super().__init__(None, srcSystem=system_id, srcComponent=component_id)
        self.robust_parsing = True
        self.replay = replay

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        if key is None or not signature_ok(key, msgbuf):
            return False
        timestamp = frame_timestamp(msgbuf)
        stream = (msgbuf[-SIGNATURE_BLOCK_LEN_BYTES], srcSystem, srcComponent)
        local = max(self.signing.timestamp, signing_timestamp_now())
        if not self.replay.accept(stream, timestamp, local):
            return False
        # as the spec: what we send next is never behind what an authenticated peer sent
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True
