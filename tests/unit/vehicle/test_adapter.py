"""The adapter's wiring against a tiny scripted vehicle over real loopback UDP, in-process."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import socket
from collections.abc import AsyncIterator
from dataclasses import replace
from pathlib import Path

import pytest

from companion.vehicle import (
    Autopilot,
    FlightMode,
    LinkState,
    VehicleAdapter,
    VehicleConfig,
    VehicleNotReady,
    VelocityEnu,
)
from swarmcore.errors import CommandRejected, CommandTimeout, CommandUnsupported
from swarmcore.geodesy import GeoPoint
from swarmcore.mavlink import mavlink2
from tests.unit.vehicle.fake_vehicle import ARDUPILOT, PX4, FakeVehicle

os.environ.setdefault("MAVLINK20", "1")

ORIGIN = GeoPoint(42.0, 12.0, 100.0)


class Rig:
    def __init__(self, vehicle: FakeVehicle, adapter: VehicleAdapter, port: int) -> None:
        self.vehicle = vehicle
        self.adapter = adapter
        self.port = port


@pytest.fixture
def config(unused_udp_port: int, tmp_path: Path) -> VehicleConfig:
    return VehicleConfig(link=f"udpin:127.0.0.1:{unused_udp_port}", origin=ORIGIN,
                         tlog_path=tmp_path / "v.tlog", link_lost_after_s=1.0,
                         link_min_wall_gap_s=0.5, heartbeat_period_s=0.2)


@contextlib.asynccontextmanager
async def start(config: VehicleConfig, autopilot: int = PX4) -> AsyncIterator[Rig]:
    port = config.link_spec.port
    vehicle = FakeVehicle(port, autopilot=autopilot)
    adapter = VehicleAdapter(config)
    async with asyncio.TaskGroup() as tg:
        runs = [tg.create_task(adapter.run()), tg.create_task(vehicle.run())]
        try:
            await adapter.wait_connected(5.0)
            yield Rig(vehicle, adapter, port)
        finally:
            for task in runs:
                task.cancel()


@pytest.fixture
async def px4(config: VehicleConfig) -> AsyncIterator[Rig]:
    async with start(config, PX4) as rig:
        yield rig


@pytest.fixture
async def ardupilot(config: VehicleConfig) -> AsyncIterator[Rig]:
    async with start(config, ARDUPILOT) as rig:
        yield rig


async def test_detects_px4_requests_rates_and_heartbeats_as_onboard_computer(px4: Rig) -> None:
    a = px4.adapter
    assert a.autopilot is Autopilot.PX4 and a.state().mode is FlightMode.HOLD
    await a.wait_for(lambda: mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
                     in px4.vehicle.seen.intervals_us, 5.0, "rate request")
    assert px4.vehicle.seen.intervals_us[mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] == 50_000
    await a.wait_for(lambda: bool(px4.vehicle.seen.heartbeats), 2.0, "companion heartbeat")
    hb = px4.vehicle.seen.heartbeats[0]
    assert (hb.type, hb.autopilot) == (18, 8)  # ONBOARD_CONTROLLER, AUTOPILOT_INVALID
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 191)


async def test_ardupilot_gets_ekf_report_requested_too(ardupilot: Rig) -> None:
    a = ardupilot.adapter
    assert a.autopilot is Autopilot.ARDUPILOT
    await a.wait_for(lambda: mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT
                     in ardupilot.vehicle.seen.intervals_us, 5.0, "EKF rate request")


async def test_ready_state_in_mission_frame(px4: Rig) -> None:
    await px4.adapter.wait_ready(5.0)
    s = px4.adapter.state()
    assert s.position_valid and (s.x_m, s.y_m, s.z_m) == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
    assert px4.adapter.clock.synced


async def test_arm_before_ready_is_rejected_with_its_result_and_ready_times_out(px4: Rig) -> None:
    px4.vehicle.ready = False
    await px4.adapter.wait_for(lambda: px4.adapter.telemetry.gps_fix_type == 1, 5.0, "no fix")
    with pytest.raises(CommandRejected) as info:
        await px4.adapter.arm()
    assert info.value.result == 2 and info.value.command == 400
    with pytest.raises(VehicleNotReady) as not_ready:
        await px4.adapter.wait_ready(0.5)
    assert any("GPS" in r for r in not_ready.value.reasons)


async def test_unsupported_and_timeout_are_reported_apart(px4: Rig) -> None:
    px4.vehicle.results[31000] = 3
    with pytest.raises(CommandUnsupported):
        await px4.adapter.command_long(31000, 1.0)
    px4.vehicle.silent.add(31001)
    px4.adapter.commands.policy = replace(px4.adapter.commands.policy, try_timeout_s=0.1)
    with pytest.raises(CommandTimeout):
        await px4.adapter.command_long(31001)
    confirmations = [m.confirmation for m in px4.vehicle.seen.commands if m.command == 31001]
    assert confirmations == [0, 1, 2]


async def test_px4_offboard_gets_a_neutral_stream_first_then_the_controller(px4: Rig) -> None:
    a, v = px4.adapter, px4.vehicle
    await a.wait_ready(5.0)
    await a.arm()
    await a.start_offboard()
    assert a.state().mode is FlightMode.OFFBOARD
    mode_cmd = next(m for m in v.seen.commands if m.command == 176)
    assert (mode_cmd.param2, mode_cmd.param3) == (6.0, 0.0)
    before = [(t, m) for t, m in v.seen.setpoints if m.vx == 0.0 and m.vy == 0.0]
    assert len(before) >= 10  # >= ~1 s at 20 Hz before the switch
    span_s = before[-1][0] - before[0][0]
    assert (len(before) - 1) / span_s > 2.0
    for _ in range(10):
        a.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))  # east
        await a.clock.sleep(0.05)
    await a.wait_for(lambda: any(m.vy == 1.0 for _, m in v.seen.setpoints), 2.0, "setpoint")
    last = v.seen.setpoints[-1][1]
    assert (last.coordinate_frame, last.type_mask, last.vx, last.vy) == (1, 1479, 0.0, 1.0)
    # The controller stops: within stale_after_s the stream stops too.
    await asyncio.sleep(0.5)
    count = len(v.seen.setpoints)
    await asyncio.sleep(0.5)
    assert len(v.seen.setpoints) == count
    assert a.streamer.stats.stale_stops >= 1


async def test_ardupilot_guided_and_takeoff_altitude_above_home(ardupilot: Rig) -> None:
    a, v = ardupilot.adapter, ardupilot.vehicle
    await a.wait_ready(5.0)
    await a.set_mode(FlightMode.OFFBOARD)  # the ArduCopter strategy's order: GUIDED, arm, take off
    await a.arm()
    await a.takeoff(12.0)
    mode_cmd = next(m for m in v.seen.commands if m.command == 176)
    assert (mode_cmd.param1, mode_cmd.param2) == (1.0, 4.0)  # custom mode, GUIDED
    takeoff = next(m for m in v.seen.commands if m.command == 22)
    assert takeoff.param7 == 12.0
    await a.rtl()
    assert a.state().mode is FlightMode.RTL


async def test_px4_takeoff_altitude_is_amsl(px4: Rig) -> None:
    await px4.adapter.wait_ready(5.0)
    await px4.adapter.arm()
    await px4.adapter.takeoff(10.0)
    takeoff = next(m for m in px4.vehicle.seen.commands if m.command == 22)
    assert takeoff.param7 == pytest.approx(110.0)  # home 100 m AMSL + 10 m
    assert math.isnan(takeoff.param5) and math.isnan(takeoff.param6)


async def test_a_raising_handler_is_logged_and_the_loop_goes_on(
    px4: Rig, caplog: pytest.LogCaptureFixture
) -> None:
    a = px4.adapter

    def boom(msg: object, rx: object) -> None:
        raise RuntimeError("handler bug")

    a._handlers["SYS_STATUS"] = boom
    beats = a.telemetry.heartbeats
    with caplog.at_level(logging.ERROR, logger="companion.vehicle.adapter"):
        await a.wait_for(lambda: a.handler_errors >= 3 and a.telemetry.heartbeats > beats + 2,
                         5.0, "more messages after a handler raised")
    assert "handler for SYS_STATUS raised" in caplog.text


async def test_unknown_type_noted_once_foreign_system_ignored_garbage_dropped(
    px4: Rig, caplog: pytest.LogCaptureFixture
) -> None:
    a, v = px4.adapter, px4.vehicle
    await a.wait_ready(5.0)
    with caplog.at_level(logging.INFO, logger="companion.vehicle.adapter"):
        for _ in range(3):
            v.send(mavlink2.MAVLink_vfr_hud_message(1.0, 1.0, 90, 50, 10.0, 0.0))
        await a.wait_for(lambda: "VFR_HUD" in a._unknown_types, 2.0, "VFR_HUD")
        await asyncio.sleep(0.1)
    assert caplog.text.count("no handler for VFR_HUD") == 1

    # Another system claims to be a PX4 far away: ignored.
    other = mavlink2.MAVLink_global_position_int_message(0, 10, 10, 0, 0, 0, 0, 0, 0)
    other.pack(mavlink2.MAVLink(None, srcSystem=9, srcComponent=1))
    foreign = a.foreign_messages
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.sendto(other.get_msgbuf(), ("127.0.0.1", px4.port))
        for _ in range(50):  # random bytes and a truncated frame
            sock.sendto(os.urandom(40), ("127.0.0.1", px4.port))
        sock.sendto(b"\xfd\x09\x00", ("127.0.0.1", px4.port))
        await a.wait_for(lambda: a.foreign_messages > foreign, 2.0, "foreign message")
    finally:
        sock.close()
    s = a.state()
    assert (s.x_m, s.y_m) == pytest.approx((0.0, 0.0), abs=0.01)
    assert a.link_state is LinkState.CONNECTED


async def test_link_lost_and_back_rerequests_rates(px4: Rig) -> None:
    a, v = px4.adapter, px4.vehicle
    await a.wait_for(lambda: len(v.seen.intervals_us) > 3, 5.0, "rates")
    v.seen.intervals_us.clear()
    v.paused = True
    await a.wait_for(lambda: a.link_state is LinkState.LOST, 5.0, "link loss")
    v.paused = False
    await a.wait_for(lambda: a.link_state is LinkState.CONNECTED, 5.0, "link back")
    await a.wait_for(lambda: len(v.seen.intervals_us) > 3, 5.0, "rates again")
    assert a.link.losses == 1 and a.link.reconnections == 1


async def test_tlog_holds_the_session(config: VehicleConfig) -> None:
    async with start(config, PX4) as rig:
        seen = rig.vehicle.seen
        await rig.adapter.wait_ready(5.0)
        await rig.adapter.wait_for(lambda: bool(seen.heartbeats), 2.0, "heartbeat")
    from pymavlink import mavutil

    assert config.tlog_path is not None
    conn = mavutil.mavlink_connection(str(config.tlog_path))
    kinds = set()
    while (msg := conn.recv_match()) is not None:
        kinds.add((msg.get_type(), msg.get_srcComponent()))
    conn.close()
    assert ("HEARTBEAT", 1) in kinds and ("HEARTBEAT", 191) in kinds
    assert ("COMMAND_LONG", 191) in kinds and ("GLOBAL_POSITION_INT", 1) in kinds


async def test_tcp_link_reconnects_when_the_vehicle_comes_back(
    unused_tcp_port: int, tmp_path: Path
) -> None:
    config = VehicleConfig(link=f"tcp:127.0.0.1:{unused_tcp_port}", origin=ORIGIN,
                           link_lost_after_s=1.0, link_min_wall_gap_s=0.5,
                           heartbeat_period_s=0.2, reconnect_delay_s=0.1,
                           tlog_path=tmp_path / "tcp.tlog")
    first = FakeVehicle(unused_tcp_port, kind="tcpin")
    async with asyncio.TaskGroup() as tg:
        first_task = tg.create_task(first.run())
        await asyncio.wait_for(first.opened.wait(), 5.0)
        adapter = VehicleAdapter(config)
        adapter_task = tg.create_task(adapter.run())
        try:
            await adapter.wait_connected(5.0)
            await adapter.wait_ready(5.0)
            first_task.cancel()  # the vehicle goes away, and its TCP server with it
            await adapter.wait_for(lambda: adapter.link_state is LinkState.LOST, 5.0, "loss")
            second = FakeVehicle(unused_tcp_port, kind="tcpin")
            second_task = tg.create_task(second.run())
            await adapter.wait_for(lambda: adapter.link_state is LinkState.CONNECTED, 10.0,
                                   "reconnection")
            assert adapter.link.reconnections == 1 and adapter.reopens == 1
            await adapter.wait_for(lambda: len(second.seen.intervals_us) > 3, 5.0,
                                   "rates requested again on the new connection")
            await adapter.arm()
            assert second.armed
            second_task.cancel()
        finally:
            adapter_task.cancel()
