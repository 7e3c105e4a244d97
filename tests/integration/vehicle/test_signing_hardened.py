"""MAVLink signing holes against `sim_vehicle_stub` as a separate process, over real UDP: the stub
listens (udpin, as a vehicle a ground station connects to), a keyed ground station arms and
disarms it, and an attacker on another port replays the captured ARM, forges a frame with a
timestamp near 2^48 into the ground station's stream and sends an unsigned HEARTBEAT (PX4 lets
HEARTBEAT through unsigned). The stub stays disarmed, answers only the ground station, never the
attacker, and the ground station's next signed commands are still accepted. A key file open to
others is refused before the stub starts."""

from __future__ import annotations

import asyncio
import os
import re
import subprocess
from pathlib import Path

import pytest

from companion.vehicle import VehicleAdapter, VehicleConfig
from swarmcore.geodesy import GeoPoint
from swarmcore.linkspec import parse_link
from swarmcore.mavlink import (
    MavlinkTransport,
    Received,
    SigningConfig,
    mavlink2,
    new_codec,
    read_signing_key_file,
)
from tests.support.stubs import stub_argv, stub_process

pytestmark = [pytest.mark.integration]

KEY = bytes(range(32))
TIMESTAMP_NEAR_MAX = (1 << 48) - 2
ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


class Collector(asyncio.DatagramProtocol):
    """A plain UDP socket: what the attacker receives."""

    def __init__(self) -> None:
        self.datagrams: list[bytes] = []

    def datagram_received(self, data: bytes, addr: tuple[str | object, int]) -> None:
        self.datagrams.append(data)


def key_file(tmp_path: Path, mode: int) -> Path:
    path = tmp_path / "mavlink.key"
    path.write_text(KEY.hex() + "\n")
    os.chmod(path, mode)
    return path


def arm_disarm(arm: bool) -> mavlink2.MAVLink_command_long_message:
    return mavlink2.MAVLink_command_long_message(
        1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0 if arm else 0.0,
        21196.0 if arm else 0.0, 0, 0, 0, 0, 0)


async def next_of(link: MavlinkTransport, msg_type: str, timeout_s: float = 5.0) -> Received:
    async with asyncio.timeout(timeout_s):
        while True:
            rx = await link.recv()
            if rx.msg.get_type() == msg_type and rx.msg.get_srcSystem() == 1:
                return rx


async def command(link: MavlinkTransport, msg: mavlink2.MAVLink_command_long_message) -> int:
    """Send `msg` once; the result of its COMMAND_ACK (TimeoutError if none)."""
    link.send(msg)
    async with asyncio.timeout(5.0):
        while True:
            ack = (await next_of(link, "COMMAND_ACK")).msg
            if ack.command == msg.command:
                return int(ack.result)


async def armed(link: MavlinkTransport) -> bool:
    return bool((await next_of(link, "HEARTBEAT")).msg.base_mode & ARMED)


async def test_stub_refuses_replay_poisoning_and_unsigned_steering(
    unused_udp_port: int, tmp_path: Path
) -> None:
    port = unused_udp_port
    stub_addr = ("127.0.0.1", port)
    argv = stub_argv(link=f"udpin:127.0.0.1:{port}", autopilot="px4", speedup=5.0, extra=(
        "--signing-key-file", str(key_file(tmp_path, 0o600)),
        "--ready-after-s", "0", "--prearm-after-s", "0"))
    sent: list[bytes] = []
    loop = asyncio.get_running_loop()
    attacker, collector = await loop.create_datagram_endpoint(Collector,
                                                              local_addr=("127.0.0.1", 0))
    with (tmp_path / "stub.log").open("wb") as log:
        proc = await asyncio.create_subprocess_exec(
            *argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log,
            env=dict(os.environ, MAVLINK20="1"))
    gcs = MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=255,
                           component_id=190, signing=SigningConfig(key=KEY),
                           tap=lambda d, b, _t: sent.append(b) if d == "tx" else None)
    try:
        async with gcs:
            heartbeat = mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
            for _ in range(100):  # until the stub is bound and answers (bounded: 20 s)
                gcs.send(heartbeat)
                try:
                    hb = await next_of(gcs, "HEARTBEAT", timeout_s=0.2)
                    break
                except TimeoutError:
                    continue
            else:
                pytest.fail("the stub never answered")
            assert hb.msg.get_signed()
            assert await command(gcs, arm_disarm(True)) == mavlink2.MAV_RESULT_ACCEPTED
            captured_arm = sent[-1]
            assert await command(gcs, arm_disarm(False)) == mavlink2.MAV_RESULT_ACCEPTED
            for _ in range(5):  # a heartbeat sent before the disarm may still be in flight
                if not await armed(gcs):
                    break
            else:
                pytest.fail("the stub did not disarm")

            # 1. the captured signed ARM, replayed from another port and from the same socket
            attacker.sendto(captured_arm, stub_addr)
            assert gcs._udp is not None
            gcs._udp.sendto(captured_arm, stub_addr)
            # 2. a forged frame in the ground station's stream with a timestamp near 2^48
            # (the captured ARM with its timestamp changed: a good CRC, a wrong signature)
            forged = bytearray(captured_arm)
            forged[-12:-6] = TIMESTAMP_NEAR_MAX.to_bytes(6, "little")
            gcs._udp.sendto(bytes(forged), stub_addr)
            attacker.sendto(bytes(forged), stub_addr)
            # 3. an unsigned HEARTBEAT from the attacker's port (allowed unsigned on PX4)
            attacker.sendto(bytes(heartbeat.pack(new_codec(250, 190))), stub_addr)

            # the genuine stream keeps flowing: a disarm (harmless), accepted, answered to us
            assert await command(gcs, arm_disarm(False)) == mavlink2.MAV_RESULT_ACCEPTED
            assert not any([await armed(gcs) for _ in range(3)])  # the replayed ARM did nothing
            # ... and a genuine ARM after the poisoning frame still works
            assert await command(gcs, arm_disarm(True)) == mavlink2.MAV_RESULT_ACCEPTED
            assert await command(gcs, arm_disarm(False)) == mavlink2.MAV_RESULT_ACCEPTED
            assert collector.datagrams == []  # the stub never answered the attacker's port
    finally:
        attacker.close()
        if proc.returncode is None:
            proc.terminate()
            async with asyncio.timeout(5.0):
                await proc.wait()
    # its drops, counted and logged on exit: two replays, two forgeries
    log_text = (tmp_path / "stub.log").read_text()
    summary = re.search(r"signature (\d+),.* replayed (\d+) of the signature", log_text)
    assert summary is not None and (int(summary[1]), int(summary[2])) == (4, 2)


def test_stub_refuses_a_key_file_open_to_others(tmp_path: Path) -> None:
    path = key_file(tmp_path, 0o644)
    argv = stub_argv(link="udpin:127.0.0.1:14540", extra=("--signing-key-file", str(path)))
    done = subprocess.run(argv, capture_output=True, text=True, timeout=30,
                          env=dict(os.environ, MAVLINK20="1"), check=False)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0
    assert f"chmod 600 {path}" in done.stderr and "0644" in done.stderr


def signed_frames(tlog: Path, component_id: int) -> list[bytes]:
    """The signed frames of system 1, `component_id` in a .tlog (8-byte time, then a frame)."""
    data = tlog.read_bytes() if tlog.exists() else b""
    frames, at = [], 0
    while at + 8 + 10 <= len(data):
        frame_at = at + 8
        signed = bool(data[frame_at + 2] & mavlink2.MAVLINK_IFLAG_SIGNED)
        end = frame_at + 10 + data[frame_at + 1] + 2 + (13 if signed else 0)
        frame = data[frame_at:end]
        if signed and tuple(frame[5:7]) == (1, component_id) and len(frame) == end - frame_at:
            frames.append(frame)
        at = end
    return frames


async def test_companion_udpin_is_not_diverted_by_a_replayed_vehicle_frame(
    unused_udp_port: int, tmp_path: Path
) -> None:
    port = unused_udp_port
    path = key_file(tmp_path, 0o600)
    loop = asyncio.get_running_loop()
    attacker, collector = await loop.create_datagram_endpoint(Collector,
                                                              local_addr=("127.0.0.1", 0))
    config = VehicleConfig(link=f"udpin:127.0.0.1:{port}", origin=GeoPoint(42.0, 12.0, 0.0),
                           signing_key=read_signing_key_file(path),
                           tlog_path=tmp_path / "flight.tlog")
    try:
        async with (
            stub_process(port=port, autopilot="px4", home="42.0,12.0,0", speedup=5.0,
                         extra=("--signing-key-file", str(path), "--ready-after-s", "0",
                                "--prearm-after-s", "0"),
                         log_path=tmp_path / "stub.log"),
            asyncio.TaskGroup() as tg,
        ):
            vehicle = VehicleAdapter(config)
            task = tg.create_task(vehicle.run())
            try:
                await replay_at_the_companion(vehicle, attacker, port, tmp_path / "flight.tlog")
            finally:
                task.cancel()
        assert collector.datagrams == []  # nothing went to the attacker
    finally:
        attacker.close()


async def replay_at_the_companion(vehicle: VehicleAdapter, attacker: asyncio.DatagramTransport,
                                  port: int, tlog: Path) -> None:
    await vehicle.wait_ready(30.0)
    for _ in range(100):  # the tlog is flushed at least once a second (bounded: 10 s)
        # frames the companion accepted from the vehicle, and one it sent (reflected back)
        own = vehicle.config.own_component_id
        captured = signed_frames(tlog, 1)[:5] + signed_frames(tlog, own)[:1]
        if len(captured) == 6:
            break
        await asyncio.sleep(0.1)
    else:
        pytest.fail("no signed vehicle frame in the companion's tlog")
    for frame in captured:
        attacker.sendto(frame, ("127.0.0.1", port))
    radio = mavlink2.MAVLink_radio_status_message(200, 200, 100, 90, 90, 0, 0)
    attacker.sendto(bytes(radio.pack(new_codec(1, 68))), ("127.0.0.1", port))  # unsigned, allowed
    await vehicle.arm()  # the companion's commands still reach the vehicle
    await vehicle.disarm()
    stats = vehicle.link_stats
    assert stats is not None and stats.replayed == len(captured)
