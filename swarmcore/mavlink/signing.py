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
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from swarmcore.errors import ConfigError
from swarmcore.mavlink.codec import mavlink2

SIGNING_KEY_LEN_BYTES = 32
_EPOCH_2015_UNIX_S = 1420070400.0
_TIMESTAMP_MAX = (1 << 48) - 1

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
