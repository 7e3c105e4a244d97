"""MAVLink 2 for the whole project: pymavlink's generated codec under an asyncio transport.

    from swarmcore.mavlink import MavlinkTransport, SigningConfig, mavlink2, parse_signing_key

See `swarmcore.mavlink.transport` for the transport and a usage example, and
`swarmcore.mavlink.signing` for keys and the unsigned allow-lists.
"""

from swarmcore.mavlink.codec import MAVLinkMessage, encoder, mavlink2, new_codec
from swarmcore.mavlink.signing import (
    ARDUPILOT_UNSIGNED_ALLOWED,
    PX4_UNSIGNED_ALLOWED,
    ReplayTable,
    SigningConfig,
    VerifyingCodec,
    parse_signing_key,
    read_signing_key_file,
    signature_ok,
    signing_timestamp_now,
)
from swarmcore.mavlink.transport import (
    Direction,
    LinkClosed,
    LinkStats,
    MavlinkTransport,
    Peer,
    Received,
    TapCallback,
)

__all__ = [
    "ARDUPILOT_UNSIGNED_ALLOWED",
    "PX4_UNSIGNED_ALLOWED",
    "Direction",
    "LinkClosed",
    "LinkStats",
    "MAVLinkMessage",
    "MavlinkTransport",
    "Peer",
    "Received",
    "ReplayTable",
    "SigningConfig",
    "TapCallback",
    "VerifyingCodec",
    "encoder",
    "mavlink2",
    "new_codec",
    "parse_signing_key",
    "read_signing_key_file",
    "signature_ok",
    "signing_timestamp_now",
]
