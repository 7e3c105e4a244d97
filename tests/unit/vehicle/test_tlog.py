"""The .tlog is in the standard format: pymavlink's own tlog reader gets every frame back."""

from __future__ import annotations

import os
import struct
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from companion.vehicle.tlog import TlogWriter
from swarmcore.mavlink import mavlink2, new_codec

T0_S = 1_765_000_000.25  # a wall time in December 2025


def frames() -> tuple[bytes, bytes, bytes]:
    vehicle = new_codec(1, 1)
    companion = new_codec(1, 191)
    hb = mavlink2.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3).pack(vehicle)
    gpi = mavlink2.MAVLink_global_position_int_message(
        5000, 420000000, 120000000, 100000, 0, 10, 20, -5, 9000).pack(vehicle)
    cmd = mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(companion)
    return hb, gpi, cmd


def test_tlog_opens_with_mavutil_and_holds_both_directions(tmp_path: Path) -> None:
    hb, gpi, cmd = frames()
    path = tmp_path / "flight.tlog"
    log = TlogWriter(path)
    log.tap("rx", hb + gpi, T0_S)  # one datagram with two frames
    log.tap("tx", cmd, T0_S + 0.5)
    log.tap("rx", b"\x00garbage\xfd\x01", T0_S + 0.7)  # not a frame: left out
    log.tap("rx", hb, T0_S + 1.0)
    log.close()
    assert log.frames_written == 4
    assert log.bytes_unframed > 0

    raw = path.read_bytes()
    (first_us,) = struct.unpack(">Q", raw[:8])
    assert first_us == int(T0_S * 1e6)
    assert raw[8:8 + len(hb)] == hb

    conn = mavutil.mavlink_connection(str(path))
    got = []
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        got.append((msg.get_type(), round(msg._timestamp, 3)))
    conn.close()
    assert got == [
        ("HEARTBEAT", round(T0_S, 3)),
        ("GLOBAL_POSITION_INT", round(T0_S, 3)),
        ("COMMAND_LONG", round(T0_S + 0.5, 3)),
        ("HEARTBEAT", round(T0_S + 1.0, 3)),
    ]


def test_stream_chunks_split_mid_frame_are_joined(tmp_path: Path) -> None:
    hb, gpi, _ = frames()
    data = hb + gpi
    path = tmp_path / "tcp.tlog"
    log = TlogWriter(path, stream=True)
    log.tap("rx", data[:7], T0_S)
    log.tap("rx", data[7:20], T0_S + 0.01)
    log.tap("rx", data[20:], T0_S + 0.02)
    log.close()
    conn = mavutil.mavlink_connection(str(path))
    types = []
    while (msg := conn.recv_match()) is not None:
        types.append(msg.get_type())
    conn.close()
    assert types == ["HEARTBEAT", "GLOBAL_POSITION_INT"]
