"""Signed MAVLink 2 frames for the tests, packed with pymavlink's plain codec (the sender side)."""

from __future__ import annotations

from swarmcore.mavlink import mavlink2, new_codec, signing_timestamp_now

KEY = bytes(range(32))
TIMESTAMP_NEAR_MAX = (1 << 48) - 2


class Sender:
    """A keyed sender (a ground station, an autopilot) whose frames we capture."""

    def __init__(self, system_id: int = 255, key: bytes | None = KEY, link_id: int = 0) -> None:
        self.codec = new_codec(system_id, 190)
        if key is not None:
            self.codec.signing.secret_key = key
            self.codec.signing.sign_outgoing = True
            self.codec.signing.link_id = link_id
            self.codec.signing.timestamp = signing_timestamp_now()

    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        if self.codec.signing.sign_outgoing:
            self.codec.signing.timestamp += 1
        return bytes(msg.pack(self.codec))

    def arm(self) -> bytes:
        return self.pack(mavlink2.MAVLink_command_long_message(
            1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))

    def heartbeat(self) -> bytes:
        return self.pack(mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))


def with_timestamp(frame: bytes, timestamp: int) -> bytes:
    """`frame` with its signing timestamp changed (its signature no longer matches: a forgery)."""
    forged = bytearray(frame)
    forged[-12:-6] = timestamp.to_bytes(6, "little")
    return bytes(forged)
