"""The vehicle adapter against `sim_vehicle_stub` as a separate process over real UDP sockets.

Both personalities: connect, wait ready, arm, take off, stream velocity setpoints and see the motion
in the mission frame, RTL and land, disarm; the link cut mid-flight (SIGSTOP / SIGCONT of the stub
process) and restored; a command refused before the vehicle is ready.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import random
import signal
import socket
from collections.abc import AsyncIterator
from dataclasses import replace
from pathlib import Path

import pytest

from companion.vehicle import (
    Autopilot,
    CommandPolicy,
    FlightMode,
    LinkState,
    VehicleAdapter,
    VehicleConfig,
    VehicleNotReady,
    VehicleState,
    VelocityEnu,
)
from swarmcore.errors import CommandRejected, CommandTimeout
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.mavlink import mavlink2
from tests.support.stubs import stub_process

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ORIGIN = GeoPoint(42.0, 12.0, 50.0)
PLANE = LocalTangentPlane(ORIGIN)
SPEEDUP = 10.0
AUTOPILOTS = ["px4", "ardupilot"]


def home_at(east_m: float, north_m: float) -> tuple[str, tuple[float, float]]:
    """The stub's --home for a point (east_m, north_m) of the mission frame."""
    geo = PLANE.to_geodetic(east_m, north_m, 0.0)
    return f"{geo.lat_deg:.8f},{geo.lon_deg:.8f},{ORIGIN.alt_m}", (east_m, north_m)


@contextlib.asynccontextmanager
async def running(config: VehicleConfig) -> AsyncIterator[VehicleAdapter]:
    adapter = VehicleAdapter(config)
    async with asyncio.TaskGroup() as tg:
        task = tg.create_task(adapter.run())
        try:
            yield adapter
        finally:
            task.cancel()


def config_for(port: int, tmp_path: Path) -> VehicleConfig:
    return VehicleConfig(link=f"udpin:127.0.0.1:{port}", origin=ORIGIN, vehicle_system_id=1,
                         tlog_path=tmp_path / "flight.tlog")


TICK_S = 0.05  # the control tick, 20 Hz of vehicle time


async def fly(vehicle: VehicleAdapter, command: VelocityEnu, duration_s: float) -> VehicleState:
    """`command` on every control tick until the telemetry reports `duration_s` vehicle seconds
    after the first one; returns that state. Timed by the telemetry, not by the clock alone: on a
    loaded machine the stub can pause while the vehicle clock extrapolates, and the last report
    would then be stale (a state from well before the end of the leg)."""
    t0 = vehicle.clock.now_s()
    for _ in range(round(duration_s / TICK_S) * 10 + 100):  # bounded: 10 times the ticks due
        state = vehicle.state()
        if state.position_time_s - t0 >= duration_s:
            return state
        vehicle.submit(command)
        await vehicle.clock.sleep(TICK_S)
    raise AssertionError(f"no telemetry {duration_s} s after the start of the leg")


async def climb(vehicle: VehicleAdapter, height_m: float) -> None:
    """Arm and take off on NAV_TAKEOFF to `height_m` above home (ArduCopter takes off in GUIDED
    only: the adapter does what it is told, the strategies know the order)."""
    if vehicle.autopilot is Autopilot.ARDUPILOT:
        await vehicle.set_mode(FlightMode.OFFBOARD)
    await vehicle.arm()
    await vehicle.takeoff(height_m)
    await vehicle.wait_altitude(height_m, 60.0)


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_flight_takeoff_velocity_rtl_land(
    autopilot: str, unused_udp_port: int, tmp_path: Path
) -> None:
    home, (home_e, home_n) = home_at(30.0, -20.0)
    async with (
        stub_process(port=unused_udp_port, autopilot=autopilot, home=home, speedup=SPEEDUP,
                     log_path=tmp_path / "stub.log"),
        running(config_for(unused_udp_port, tmp_path)) as vehicle,
    ):
        await vehicle.wait_connected(15.0)
        await vehicle.wait_ready(60.0)
        # Telemetry at the requested rate (ArduPilot streams little until asked): 20 Hz.
        count = vehicle.received.get("GLOBAL_POSITION_INT", 0)
        await vehicle.clock.sleep(2.0)
        assert vehicle.received["GLOBAL_POSITION_INT"] - count >= 30
        s = vehicle.state()
        # The stub's own origin is its home; in the mission frame it sits where the plan says.
        assert (s.x_m, s.y_m) == pytest.approx((home_e, home_n), abs=0.5)
        assert not s.armed and not s.in_air

        await climb(vehicle, 10.0)
        await vehicle.start_offboard()
        assert vehicle.state().mode is FlightMode.OFFBOARD

        start = vehicle.state()
        end = await fly(vehicle, VelocityEnu(0.0, 2.0, 0.0, 0.0), 10.0)  # 2 m/s north, 10 s
        assert end.mode is FlightMode.OFFBOARD
        moved_n = end.y_m - start.y_m
        # The autopilots' responses to this step (docs/stub.md, "Velocity response", 2 m/s for
        # 10 s as measured on SITL): PX4 OFFBOARD's velocity PID against the SIH drag never
        # quite gets there, 15.5 m and 1.81 m/s at the end (the stub 15.4 m, 1.81 m/s; 1.62 m/s
        # after 5 s, still rising: hence 10 s, where it changes by 0.03 m/s per second);
        # ArduCopter GUIDED's jerk-limited shaping is at 2 m/s within 3 s, 18.3 m (SITL and
        # stub). A stub that ignored the setpoint would not move, an ideal one would fly 20 m.
        distance_m, speed_m_s = (15.4, 1.81) if autopilot == "px4" else (18.3, 2.0)
        flown_s = end.position_time_s - start.position_time_s
        flown = f"{moved_n:.2f} m north, {end.vy_m_s:.2f} m/s at the end, in {flown_s:.2f} s"
        assert moved_n == pytest.approx(distance_m, abs=1.0), flown
        assert end.vy_m_s == pytest.approx(speed_m_s, abs=0.15), flown
        assert abs(end.x_m - start.x_m) < 1.0
        assert abs(end.z_m - start.z_m) < 1.0

        turned = await fly(vehicle, VelocityEnu(-1.5, 0.0, 0.0, 0.3), 3.0)  # west, turning left
        # the same responses from 2 m/s north to 1.5 m/s west, 3 s: the stub's calibrated models
        # give 2.7 m west for PX4 (0.75 of the 3.6 m that 3 s of a 2 m/s step cover; the SITL
        # figures above give 3.5 m) and 3.1 m for ArduCopter; an ideal response 4.5 m
        west_m = end.x_m - turned.x_m
        assert west_m == pytest.approx(2.7 if autopilot == "px4" else 3.1, abs=0.4), west_m
        assert vehicle.streamer.stats.rejected_non_finite == 0

        await vehicle.rtl()
        await vehicle.wait_landed(120.0)
        s = vehicle.state()
        assert math.hypot(s.x_m - home_e, s.y_m - home_n) < 2.0
        if s.armed:
            await vehicle.disarm()
        await vehicle.wait_for(lambda: not vehicle.state().armed, 10.0, "disarmed")
        sent_setpoints = vehicle.streamer.stats.sent

    # The flight's .tlog opens with pymavlink's reader and holds both sides of the traffic.
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    counts: dict[tuple[str, int], int] = {}
    while (msg := conn.recv_match()) is not None:
        key = (msg.get_type(), msg.get_srcComponent())
        counts[key] = counts.get(key, 0) + 1
    conn.close()
    assert counts[("HEARTBEAT", 1)] > 5 and counts[("HEARTBEAT", 191)] > 5
    assert counts[("SET_POSITION_TARGET_LOCAL_NED", 191)] == sent_setpoints
    assert counts[("COMMAND_ACK", 1)] >= 5


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_link_cut_mid_flight_and_restored(
    autopilot: str, unused_udp_port: int, tmp_path: Path
) -> None:
    home, _ = home_at(0.0, 0.0)
    async with (
        stub_process(port=unused_udp_port, autopilot=autopilot, home=home, speedup=SPEEDUP,
                     log_path=tmp_path / "stub.log") as proc,
        running(config_for(unused_udp_port, tmp_path)) as vehicle,
    ):
        await vehicle.wait_ready(60.0)
        await climb(vehicle, 8.0)
        await vehicle.start_offboard()
        await fly(vehicle, VelocityEnu(1.0, 0.0, 0.0, 0.0), 1.0)

        os.kill(proc.pid, signal.SIGSTOP)  # the vehicle link goes silent mid-flight
        try:
            await vehicle.wait_for(lambda: vehicle.link_state is LinkState.LOST, 15.0,
                                   "link loss")
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        await vehicle.wait_for(lambda: vehicle.link_state is LinkState.CONNECTED, 15.0,
                               "link back")
        assert vehicle.link.losses == 1 and vehicle.link.reconnections == 1
        seen_s = vehicle.state().position_time_s
        await vehicle.wait_for(lambda: vehicle.state().position_time_s > seen_s + 0.5, 10.0,
                               "fresh telemetry after the cut")
        # Commands work again: bring it down.
        await vehicle.land()
        await vehicle.wait_landed(120.0)


@pytest.mark.parametrize(("autopilot", "expected_result"), [("px4", 1), ("ardupilot", 4)])
async def test_arm_before_ready_is_rejected_with_its_result(
    autopilot: str, expected_result: int, unused_udp_port: int, tmp_path: Path
) -> None:
    home, _ = home_at(0.0, 0.0)
    async with (
        stub_process(port=unused_udp_port, autopilot=autopilot, home=home, speedup=1.0,
                     extra=("--ready-after-s", "60"), log_path=tmp_path / "stub.log"),
        running(config_for(unused_udp_port, tmp_path)) as vehicle,
    ):
        await vehicle.wait_connected(15.0)
        with pytest.raises(VehicleNotReady) as not_ready:
            await vehicle.wait_ready(1.0)
        assert any("position" in reason for reason in not_ready.value.reasons)
        with pytest.raises(CommandRejected) as info:
            await vehicle.arm()
        assert info.value.result == expected_result
        assert not vehicle.state().armed


async def test_two_vehicles_at_different_homes_share_one_mission_frame(
    unused_udp_port_factory: object, tmp_path: Path
) -> None:
    ports = [unused_udp_port_factory(), unused_udp_port_factory()]  # type: ignore[operator]
    homes = [home_at(-40.0, 10.0), home_at(25.0, 60.0)]
    async with contextlib.AsyncExitStack() as stack:
        vehicles = []
        for i, (port, (home, _)) in enumerate(zip(ports, homes, strict=True)):
            sysid = i + 1
            await stack.enter_async_context(stub_process(
                port=port, autopilot=AUTOPILOTS[i], home=home, sysid=sysid, speedup=SPEEDUP))
            config = VehicleConfig(link=f"udpin:127.0.0.1:{port}", origin=ORIGIN,
                                   vehicle_system_id=sysid)
            vehicles.append(await stack.enter_async_context(running(config)))
        for vehicle in vehicles:
            await vehicle.wait_ready(60.0)
        states = [v.state() for v in vehicles]
        for state, (_, (east_m, north_m)) in zip(states, homes, strict=True):
            assert (state.x_m, state.y_m) == pytest.approx((east_m, north_m), abs=0.5)
        gap_m = math.dist((states[0].x_m, states[0].y_m), (states[1].x_m, states[1].y_m))
        assert gap_m == pytest.approx(math.hypot(65.0, 50.0), abs=0.5)


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_signed_link(autopilot: str, unused_udp_port: int, tmp_path: Path) -> None:
    key_hex = "42" * 32
    home, _ = home_at(0.0, 0.0)
    async with stub_process(port=unused_udp_port, autopilot=autopilot, home=home,
                            speedup=SPEEDUP, extra=("--signing-key", key_hex),
                            log_path=tmp_path / "stub.log"):
        config = VehicleConfig(link=f"udpin:127.0.0.1:{unused_udp_port}", origin=ORIGIN,
                               signing_key=bytes.fromhex(key_hex))
        async with running(config) as vehicle:
            await vehicle.wait_ready(60.0)
            await vehicle.arm()  # a signed command, accepted
            await vehicle.disarm()
        # Without the key the vehicle is still seen, but it ignores our unsigned commands.
        config = replace(config, signing_key=None,
                         command_policy=CommandPolicy(try_timeout_s=0.3))
        async with running(config) as vehicle:
            await vehicle.wait_ready(60.0)
            with pytest.raises(CommandTimeout):
                await vehicle.arm()


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_controller_stall_stops_the_stream_and_the_autopilot_failsafe_acts(
    autopilot: str, unused_udp_port: int, tmp_path: Path
) -> None:
    home, _ = home_at(0.0, 0.0)
    async with (
        stub_process(port=unused_udp_port, autopilot=autopilot, home=home, speedup=SPEEDUP,
                     extra=("--param", "COM_OBL_RC_ACT=5") if autopilot == "px4" else (),
                     log_path=tmp_path / "stub.log"),
        running(config_for(unused_udp_port, tmp_path)) as vehicle,
    ):
        await vehicle.wait_ready(60.0)
        await climb(vehicle, 8.0)
        await vehicle.start_offboard()
        moving = await fly(vehicle, VelocityEnu(2.0, 0.0, 0.0, 0.0), 3.0)
        # moving as commanded (docs/stub.md, "Velocity response", 3 s of a 2 m/s step): PX4
        # OFFBOARD's velocity PID against the SIH drag 1.55 m/s on SITL (the stub 1.50),
        # ArduCopter GUIDED 1.96 m/s (the stub 1.99)
        speed_m_s = 1.52 if autopilot == "px4" else 1.98
        assert moving.vx_m_s == pytest.approx(speed_m_s, abs=0.15)
        # The controller hangs: no more submits. The streamer must go quiet by itself...
        stalled_s = vehicle.clock.now_s()
        await vehicle.wait_for(lambda: vehicle.streamer.stats.stale_stops >= 1, 5.0,
                               "the stream to stop")
        sent = vehicle.streamer.stats.sent
        # ...and the autopilot's own failsafe takes over: PX4 COM_OF_LOSS_T (1 s) -> hold
        # (COM_OBL_RC_ACT 5, as deploy/ sets it),
        # ArduPilot GUID_TIMEOUT (3 s) -> stop and hover, still in GUIDED.
        if autopilot == "px4":
            await vehicle.wait_for(lambda: vehicle.state().mode is FlightMode.HOLD, 10.0,
                                   "PX4 offboard-loss failsafe")
        else:
            await vehicle.wait_for(lambda: abs(vehicle.state().vx_m_s) < 0.2, 10.0,
                                   "ArduPilot GUID_TIMEOUT stop")
            assert vehicle.state().mode is FlightMode.OFFBOARD
        # Not before the autopilot's own timeout (1 s / 3 s of vehicle time).
        assert vehicle.clock.now_s() - stalled_s > (0.9 if autopilot == "px4" else 2.7)
        assert vehicle.streamer.stats.sent == sent  # nothing was sent after the stop
        await vehicle.land()
        await vehicle.wait_landed(120.0)


async def test_garbage_on_the_link_mid_flight_changes_nothing(
    unused_udp_port: int, tmp_path: Path
) -> None:
    home, _ = home_at(0.0, 0.0)
    async with (
        stub_process(port=unused_udp_port, autopilot="px4", home=home, speedup=SPEEDUP,
                     log_path=tmp_path / "stub.log"),
        running(config_for(unused_udp_port, tmp_path)) as vehicle,
    ):
        await vehicle.wait_ready(60.0)
        await climb(vehicle, 8.0)
        await vehicle.start_offboard()
        start = vehicle.state()
        rng = random.Random(5)
        good = mavlink2.MAVLink_global_position_int_message(
            0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mavlink2.MAVLink(None, 1, 1))
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sprayed = 0
        try:
            t0 = vehicle.clock.now_s()
            # 2 m/s east while the link is sprayed, until the telemetry is 4 s on (see fly)
            for _ in range(round(4.0 / TICK_S) * 10 + 100):
                if vehicle.state().position_time_s - t0 >= 4.0:
                    break
                vehicle.submit(VelocityEnu(2.0, 0.0, 0.0, 0.0))
                # 100 datagrams per vehicle second, however late this tick is on a loaded machine
                due = round((vehicle.clock.now_s() - t0) / TICK_S + 1) * 5
                for _ in range(min(due - sprayed, 50)):
                    if rng.random() < 0.5:
                        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80)))
                    else:  # a real frame with one byte flipped: bad CRC
                        flip = bytearray(good)
                        flip[rng.randrange(1, len(flip))] ^= 1 << rng.randrange(8)
                        junk = bytes(flip)
                    sock.sendto(junk, ("127.0.0.1", unused_udp_port))
                    sprayed += 1
                await vehicle.clock.sleep(TICK_S)
            else:
                raise AssertionError("no telemetry 4 s after the start of the leg")
        finally:
            sock.close()
        end = vehicle.state()
        assert vehicle.handler_errors == 0 and vehicle.telemetry.dropped == 0
        stats = vehicle.link_stats
        # dropped by the transport and counted (some datagrams count twice: a bad prefix, then
        # a cut frame)
        assert sprayed >= 300
        assert stats is not None and stats.bad_frames >= sprayed * 0.9, (sprayed, stats)
        assert vehicle.state().mode is FlightMode.OFFBOARD
        # the commanded motion, nothing else: 2 m/s for 4 s through PX4 OFFBOARD's velocity PID
        # against the SIH drag covers about 5.2 m on SITL, 5.1 m on the stub (docs/stub.md,
        # "Velocity response": 1.29 m/s after 1 s, 1.55 after 3 s); 0 if the setpoints were
        # lost in the garbage, 8 for an ideal response
        moved_e = end.x_m - start.x_m
        assert 4.5 < moved_e < 6.0, moved_e
        assert abs(end.y_m - start.y_m) < 0.5
        assert vehicle.link_state is LinkState.CONNECTED
        await vehicle.land()
        await vehicle.wait_landed(120.0)
