"""A frame of a message our dialect lacks (PX4 main sends some) is counted by its real id and
logged once per id; the link goes on delivering what it knows."""

from __future__ import annotations

import asyncio
import logging
import socket
import struct

import pytest

from swarmcore.linkspec import parse_link
from swarmcore.mavlink import MavlinkTransport, encoder, mavlink2

UNKNOWN_ID = 0xF00D  # 61453: no such message in pymavlink 2.4.50's dialect


def unknown_frame(seq: int, msg_id: int = UNKNOWN_ID) -> bytes:
    payload = b"\x01\x02\x03\x04"
    header = struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, seq & 0xFF, 1, 1)
    return header + struct.pack("<I", msg_id)[:3] + payload + b"\x00\x00"  # CRC unknowable


async def test_unknown_ids_are_counted_by_real_id_and_logged_once(
    unused_udp_port: int, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="swarmcore.mavlink.transport")
    spec = parse_link(f"udpin:127.0.0.1:{unused_udp_port}")
    heartbeat = mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(encoder(1, 1))
    async with MavlinkTransport(spec, system_id=255, component_id=190) as link:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for seq in range(5):
                tx.sendto(unknown_frame(seq), ("127.0.0.1", unused_udp_port))
            tx.sendto(bytes(heartbeat), ("127.0.0.1", unused_udp_port))
            rx = await asyncio.wait_for(link.recv(), 2.0)
        assert rx.msg.get_type() == "HEARTBEAT"
        assert link.stats.unknown_ids == {UNKNOWN_ID: 5}
    notes = [r for r in caplog.records if str(UNKNOWN_ID) in r.getMessage()]
    assert len(notes) == 1 and "-2" not in notes[0].getMessage()
