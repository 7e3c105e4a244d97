"""The shared MAVLink transport over real loopback sockets and a pty pair."""

from __future__ import annotations

import asyncio
import os

import pytest

from swarmcore.errors import ConfigError, LinkError
from swarmcore.linkspec import parse_link
from swarmcore.mavlink import (
    MavlinkTransport,
    Received,
    SigningConfig,
    mavlink2,
    new_codec,
    parse_signing_key,
)

KEY = bytes(range(32))


def heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )


async def recv_type(link: MavlinkTransport, msg_type: str, timeout_s: float = 2.0) -> Received:
    async with asyncio.timeout(timeout_s):
        while True:
            rx = await link.recv()
            if rx.msg.get_type() == msg_type:
                return rx


async def test_udpout_sends_first_and_udpin_answers_the_last_speaker(unused_udp_port: int) -> None:
    spec_in = parse_link(f"udpin:127.0.0.1:{unused_udp_port}")
    spec_out = parse_link(f"udpout:127.0.0.1:{unused_udp_port}")
    async with (
        MavlinkTransport(spec_in, system_id=255, component_id=190) as server,
        MavlinkTransport(spec_out, system_id=1, component_id=1) as vehicle_a,
        MavlinkTransport(spec_out, system_id=2, component_id=1) as vehicle_b,
    ):
        assert not server.send(heartbeat()), "udpin must not send before anyone spoke"
        assert vehicle_a.send(heartbeat())
        rx_a = await recv_type(server, "HEARTBEAT")
        assert rx_a.msg.get_srcSystem() == 1
        assert rx_a.peer == vehicle_a.local_address
        assert vehicle_b.send(heartbeat())
        rx_b = await recv_type(server, "HEARTBEAT")
        assert rx_b.msg.get_srcSystem() == 2
        assert set(server.peers) == {vehicle_a.local_address, vehicle_b.local_address}
        # answers whoever spoke last: vehicle b
        assert server.send(heartbeat())
        rx = await recv_type(vehicle_b, "HEARTBEAT")
        assert rx.msg.get_srcSystem() == 255 and rx.msg.get_srcComponent() == 190
        assert vehicle_a.recv_nowait() is None
        # an explicit peer reaches vehicle a
        assert server.send(heartbeat(), peer=vehicle_a.local_address)
        await recv_type(vehicle_a, "HEARTBEAT")
        assert server.stats.frames_rx == 2 and server.stats.frames_tx == 2


async def test_sequence_numbers_advance_per_peer(unused_udp_port: int) -> None:
    spec_in = parse_link(f"udpin:127.0.0.1:{unused_udp_port}")
    spec_out = parse_link(f"udpout:127.0.0.1:{unused_udp_port}")
    async with (
        MavlinkTransport(spec_in, system_id=255, component_id=190) as server,
        MavlinkTransport(spec_out, system_id=1, component_id=1) as vehicle,
    ):
        for _ in range(3):
            vehicle.send(heartbeat())
        seqs = [(await recv_type(server, "HEARTBEAT")).msg.get_seq() for _ in range(3)]
        assert seqs == [0, 1, 2]


async def test_tcpin_and_tcp(unused_tcp_port: int) -> None:
    async with MavlinkTransport(
        parse_link(f"tcpin:127.0.0.1:{unused_tcp_port}"), system_id=1, component_id=1
    ) as server:
        async with MavlinkTransport(
            parse_link(f"tcp:127.0.0.1:{unused_tcp_port}"), system_id=255, component_id=190
        ) as client:
            client.send(heartbeat())
            rx = await recv_type(server, "HEARTBEAT")
            assert rx.msg.get_srcSystem() == 255
            assert server.send(heartbeat())
            assert (await recv_type(client, "HEARTBEAT")).msg.get_srcSystem() == 1
        # the client went away: the server drops it and goes on
        for _ in range(200):
            if not server.peers:
                break
            await asyncio.sleep(0.01)
        assert not server.peers


async def test_tcp_to_nobody_is_a_link_error(unused_tcp_port: int) -> None:
    link = MavlinkTransport(
        parse_link(f"tcp:127.0.0.1:{unused_tcp_port}"), system_id=1, component_id=1
    )
    with pytest.raises(LinkError, match="cannot open"):
        await link.open()


async def test_serial_over_a_pty_pair() -> None:
    master_fd, slave_fd = os.openpty()
    try:
        spec = parse_link(f"serial:{os.ttyname(slave_fd)}:115200")
        async with MavlinkTransport(spec, system_id=1, component_id=1) as link:
            peer_codec = new_codec(255, 190)
            os.write(master_fd, heartbeat().pack(peer_codec))
            rx = await recv_type(link, "HEARTBEAT")
            assert rx.msg.get_srcSystem() == 255
            assert link.send(heartbeat())
            loop = asyncio.get_running_loop()
            got: list = []
            ready = asyncio.Event()

            def readable() -> None:
                got.extend(peer_codec.parse_buffer(os.read(master_fd, 1024)) or [])
                if got:
                    ready.set()

            loop.add_reader(master_fd, readable)
            try:
                async with asyncio.timeout(2.0):
                    await ready.wait()
            finally:
                loop.remove_reader(master_fd)
            assert got[0].get_type() == "HEARTBEAT" and got[0].get_srcSystem() == 1
    finally:
        os.close(master_fd)
        os.close(slave_fd)


async def test_bad_input_is_counted_never_raised(unused_udp_port: int) -> None:
    taps: list[tuple[str, bytes]] = []
    spec_in = parse_link(f"udpin:127.0.0.1:{unused_udp_port}")
    async with (
        MavlinkTransport(
            spec_in, system_id=1, component_id=1, tap=lambda d, b, _t: taps.append((d, b))
        ) as server,
        MavlinkTransport(
            parse_link(f"udpout:127.0.0.1:{unused_udp_port}"), system_id=255, component_id=190
        ) as client,
    ):
        codec = new_codec(255, 190)
        good = heartbeat().pack(codec)
        corrupt = bytearray(good)
        corrupt[-1] ^= 0xFF
        assert client._udp is not None
        client._udp.sendto(b"\x00garbage\x01\x02", client.last_peer)
        client._udp.sendto(bytes(corrupt), client.last_peer)
        client._udp.sendto(good[:5], client.last_peer)  # truncated
        client._udp.sendto(good, client.last_peer)
        await recv_type(server, "HEARTBEAT")
        stats = server.stats
        assert stats.bad_prefix >= 1
        assert stats.bad_crc == 1
        assert stats.bad_other >= 1
        assert stats.frames_rx == 1
        assert [d for d, _ in taps].count("rx") == 4
        assert taps[-1] == ("rx", good)


async def test_signing_accepts_signed_and_rejects_unsigned_and_wrong_key(
    unused_udp_port: int,
) -> None:
    port = unused_udp_port
    required = SigningConfig(key=KEY, require_signed=True)
    async with (
        MavlinkTransport(
            parse_link(f"udpin:127.0.0.1:{port}"), system_id=1, component_id=1, signing=required
        ) as vehicle,
        MavlinkTransport(
            parse_link(f"udpout:127.0.0.1:{port}"),
            system_id=255, component_id=190, signing=SigningConfig(key=KEY),
        ) as good_client,
        MavlinkTransport(
            parse_link(f"udpout:127.0.0.1:{port}"), system_id=254, component_id=190
        ) as unsigned_client,
        MavlinkTransport(
            parse_link(f"udpout:127.0.0.1:{port}"),
            system_id=253, component_id=190, signing=SigningConfig(key=bytes(32)),
        ) as wrong_client,
    ):
        unsigned_client.send(heartbeat())
        wrong_client.send(heartbeat())
        good_client.send(heartbeat())
        rx = await recv_type(vehicle, "HEARTBEAT")
        assert rx.msg.get_srcSystem() == 255
        assert rx.msg.get_signed()
        assert vehicle.stats.bad_signature == 2
        # the vehicle signs its answer; the keyed client checks it
        vehicle.send(heartbeat())
        answer = await recv_type(good_client, "HEARTBEAT")
        assert answer.msg.get_signed()
        # a replayed signed frame (same timestamp) is refused
        replay = rx.msg.get_msgbuf()
        assert good_client._udp is not None
        good_client._udp.sendto(bytes(replay), good_client.last_peer)
        good_client.send(heartbeat())
        await recv_type(vehicle, "HEARTBEAT")
        assert vehicle.stats.bad_signature == 3


async def test_signing_allow_list_lets_heartbeat_through_unsigned(unused_udp_port: int) -> None:
    port = unused_udp_port
    signing = SigningConfig(
        key=KEY, allow_unsigned=frozenset({mavlink2.MAVLINK_MSG_ID_HEARTBEAT})
    )
    async with (
        MavlinkTransport(
            parse_link(f"udpin:127.0.0.1:{port}"), system_id=1, component_id=1, signing=signing
        ) as vehicle,
        MavlinkTransport(
            parse_link(f"udpout:127.0.0.1:{port}"), system_id=254, component_id=190
        ) as client,
    ):
        client.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        client.send(heartbeat())
        rx = await recv_type(vehicle, "HEARTBEAT")
        assert not rx.msg.get_signed()
        assert vehicle.stats.bad_signature == 1  # the COMMAND_LONG
        assert vehicle.recv_nowait() is None


async def test_close_ends_iteration_and_recv(unused_udp_port: int) -> None:
    link = MavlinkTransport(
        parse_link(f"udpin:127.0.0.1:{unused_udp_port}"), system_id=1, component_id=1
    )
    await link.open()

    async def consume() -> int:
        return sum([1 async for _ in link])

    task = asyncio.create_task(consume())
    await asyncio.sleep(0)
    await link.close()
    async with asyncio.timeout(1.0):
        assert await task == 0
    assert not link.send(heartbeat())


def test_parse_signing_key() -> None:
    assert parse_signing_key("00" * 32) == bytes(32)
    with pytest.raises(ConfigError, match="64 hex digits"):
        parse_signing_key("abcd")
    with pytest.raises(ConfigError, match="hex"):
        parse_signing_key("zz" * 32)


async def test_tx_tap_and_signing_timestamps_increase(unused_udp_port: int) -> None:
    taps: list[tuple[str, bytes, float]] = []
    port = unused_udp_port
    async with (
        MavlinkTransport(parse_link(f"udpin:127.0.0.1:{port}"), system_id=255, component_id=190,
                         signing=SigningConfig(key=KEY)) as server,
        MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=1, component_id=1,
                         signing=SigningConfig(key=KEY),
                         tap=lambda d, b, t: taps.append((d, b, t))) as vehicle,
    ):
        for _ in range(20):
            vehicle.send(heartbeat())
        stamps = []
        for _ in range(20):
            rx = await recv_type(server, "HEARTBEAT")
            buf = bytes(rx.msg.get_msgbuf())
            stamps.append(int.from_bytes(buf[-12:-6], "little"))  # the 48-bit timestamp
        assert stamps == sorted(stamps) and len(set(stamps)) == 20
        assert all(0 < s < 1 << 48 for s in stamps)
        sent = [b for d, b, _ in taps if d == "tx"]
        assert len(sent) == 20 and all(b[0] == 0xFD for b in sent)
        assert server.stats.bad_signature == 0 and server.stats.frames_rx == 20


# ----------------------------------------------------------------- signing, hardened
# (captured frames replayed or forged over real sockets; docs/stub.md, "Signing")

TIMESTAMP_NEAR_MAX = (1 << 48) - 2


def arm_command() -> mavlink2.MAVLink_command_long_message:
    return mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


async def types_until(link: MavlinkTransport, msg_type: str) -> list[str]:
    """The types of every message received up to and including the next `msg_type`."""
    seen: list[str] = []
    async with asyncio.timeout(2.0):
        while not seen or seen[-1] != msg_type:
            seen.append((await link.recv()).msg.get_type())
    return seen


async def until_received(link: MavlinkTransport, bytes_rx: int) -> None:
    """Until `link` has taken in `bytes_rx` bytes in all (bounded: 2 s)."""
    for _ in range(200):
        if link.stats.bytes_rx >= bytes_rx:
            return
        await asyncio.sleep(0.01)
    pytest.fail(f"only {link.stats.bytes_rx} of {bytes_rx} bytes arrived")


def forged(frame: bytes, timestamp: int) -> bytes:
    """`frame` (signed) with another timestamp: its signature no longer matches."""
    out = bytearray(frame)
    out[-12:-6] = timestamp.to_bytes(6, "little")
    return bytes(out)


async def test_signed_frame_replayed_from_another_port_is_refused_and_steers_nothing(
    unused_udp_port: int,
) -> None:
    port = unused_udp_port
    sent: list[bytes] = []
    async with (
        MavlinkTransport(parse_link(f"udpin:127.0.0.1:{port}"), system_id=1, component_id=1,
                         signing=SigningConfig(key=KEY)) as vehicle,
        MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=255,
                         component_id=190, signing=SigningConfig(key=KEY),
                         tap=lambda d, b, _t: sent.append(b) if d == "tx" else None) as gcs,
        MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=250,
                         component_id=190) as attacker,
    ):
        gcs.send(arm_command())
        assert (await recv_type(vehicle, "COMMAND_LONG")).peer == gcs.local_address
        assert attacker._udp is not None
        before = vehicle.stats.bytes_rx
        attacker._udp.sendto(sent[-1], ("127.0.0.1", port))  # the captured frame, replayed
        await until_received(vehicle, before + len(sent[-1]))
        gcs.send(heartbeat())
        assert await types_until(vehicle, "HEARTBEAT") == ["HEARTBEAT"]
        assert vehicle.stats.bad_signature == 1 and vehicle.stats.replayed == 1
        # udpin still answers the ground station, never the replaying port
        assert vehicle.last_peer == gcs.local_address
        vehicle.send(heartbeat())
        await recv_type(gcs, "HEARTBEAT")
        assert attacker.recv_nowait() is None


async def test_signed_frame_replayed_over_another_tcp_connection_is_refused(
    unused_tcp_port: int,
) -> None:
    port = unused_tcp_port
    sent: list[bytes] = []
    async with (
        MavlinkTransport(parse_link(f"tcpin:127.0.0.1:{port}"), system_id=1, component_id=1,
                         signing=SigningConfig(key=KEY)) as vehicle,
        MavlinkTransport(parse_link(f"tcp:127.0.0.1:{port}"), system_id=255, component_id=190,
                         signing=SigningConfig(key=KEY),
                         tap=lambda d, b, _t: sent.append(b) if d == "tx" else None) as gcs,
    ):
        gcs.send(arm_command())
        await recv_type(vehicle, "COMMAND_LONG")
        _reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            before = vehicle.stats.bytes_rx
            writer.write(sent[-1])
            await writer.drain()
            await until_received(vehicle, before + len(sent[-1]))
            gcs.send(heartbeat())
            assert await types_until(vehicle, "HEARTBEAT") == ["HEARTBEAT"]
            assert vehicle.stats.replayed == 1
        finally:
            writer.close()
            await writer.wait_closed()


async def test_timestamp_poisoning_frame_then_genuine_signed_frames_keep_flowing(
    unused_udp_port: int,
) -> None:
    port = unused_udp_port
    sent: list[bytes] = []
    async with (
        MavlinkTransport(parse_link(f"udpin:127.0.0.1:{port}"), system_id=1, component_id=1,
                         signing=SigningConfig(key=KEY)) as vehicle,
        MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=255,
                         component_id=190, signing=SigningConfig(key=KEY),
                         tap=lambda d, b, _t: sent.append(b) if d == "tx" else None) as gcs,
    ):
        gcs.send(heartbeat())
        await recv_type(vehicle, "HEARTBEAT")
        # one forged frame in the ground station's own stream, from its own source port
        assert gcs._udp is not None
        gcs._udp.sendto(forged(sent[-1], TIMESTAMP_NEAR_MAX), ("127.0.0.1", port))
        for _ in range(10):
            gcs.send(arm_command())
        for _ in range(10):
            rx = await recv_type(vehicle, "COMMAND_LONG")
            assert rx.msg.get_signed()
        assert vehicle.stats.bad_signature == 1 and vehicle.stats.replayed == 0


async def test_unsigned_allow_listed_heartbeat_does_not_move_the_udpin_reply_peer(
    unused_udp_port: int,
) -> None:
    port = unused_udp_port
    signing = SigningConfig(key=KEY, allow_unsigned=frozenset({mavlink2.MAVLINK_MSG_ID_HEARTBEAT}))
    async with (
        MavlinkTransport(parse_link(f"udpin:127.0.0.1:{port}"), system_id=1, component_id=1,
                         signing=signing) as vehicle,
        MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=255,
                         component_id=190, signing=SigningConfig(key=KEY)) as gcs,
        MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=250,
                         component_id=190) as stranger,
    ):
        gcs.send(heartbeat())
        await recv_type(vehicle, "HEARTBEAT")
        stranger.send(heartbeat())
        rx = await recv_type(vehicle, "HEARTBEAT")  # delivered (the allow-list) ...
        assert rx.peer == stranger.local_address and not rx.msg.get_signed()
        assert vehicle.last_peer == gcs.local_address  # ... but it steers nothing
        vehicle.send(heartbeat())
        await recv_type(gcs, "HEARTBEAT")
        assert stranger.recv_nowait() is None
