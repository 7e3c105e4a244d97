"""Stub conformance with MAVSDK-Python 4.x (a direct binding of the C++ library, an
independent MAVLink client): connect, position and health, arm, offboard with a velocity
setpoint sent once and offboard started at once (no retry), see it move, stop offboard, land,
disarm (PX4); the GUIDED path (ArduPilot)."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable
from typing import TypeVar

import pytest
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from tests.integration.stub.stubproc import stub_args

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(90)]
ON_GROUND = 1  # MAVSDK LandedState.ON_GROUND
T = TypeVar("T")


async def _first(agen: AsyncIterator[T], predicate: Callable[[T], bool], timeout_s: float) -> T:
    async with asyncio.timeout(timeout_s):
        async for value in agen:
            if predicate(value):
                return value
    raise AssertionError("subscription ended")


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
async def test_mavsdk_flight(stubs, unused_udp_port, autopilot):
    port = unused_udp_port
    land_param = "MPC_LAND_SPEED=2" if autopilot == "px4" else "LAND_SPEED=200"
    stub = stubs([*stub_args(port, autopilot=autopilot, speedup=4.0, ready_after_s=2.0),
                  "--param", land_param])
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None
        expected = Autopilot.PX4 if autopilot == "px4" else Autopilot.ARDUPILOT
        assert await system.autopilot_type() == expected
        telemetry, action, offboard = (TelemetryAsync(system), ActionAsync(system),
                                       OffboardAsync(system))
        if autopilot == "ardupilot":  # ArduPilot streams little until asked
            await telemetry.set_rate_position(10.0)
            await telemetry.set_rate_position_velocity_ned(10.0)
            await telemetry.set_rate_landed_state(4.0)
        health = await _first(telemetry.subscribe_health(),
                              lambda h: h.is_global_position_ok and h.is_home_position_ok, 15.0)
        assert health.is_armable and health.is_local_position_ok
        position = await _first(telemetry.subscribe_position(), lambda p: True, 5.0)
        assert position.latitude_deg == pytest.approx(42.0, abs=1e-6)
        assert position.longitude_deg == pytest.approx(12.0, abs=1e-6)
        await action.arm()
        await _first(telemetry.subscribe_armed(), lambda armed: armed, 5.0)
        if autopilot == "ardupilot":  # GUIDED takeoff first: ArduPilot ignores targets landed
            await action.set_takeoff_altitude(3.0)
            await action.takeoff()
            await _first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.8,
                         10.0)
        # MAVSDK's canonical sequence: one setpoint, then start at once, no retry (PX4 accepts
        # OFFBOARD once one setpoint arrived within COM_OF_LOSS_T, measured on SITL)
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -1.0, 0.0))
        await offboard.start()
        assert await offboard.is_active()
        start = await _first(telemetry.subscribe_position_velocity_ned(), lambda pv: True, 5.0)
        await offboard.set_velocity_ned(VelocityNedYaw(1.5, -1.0, -0.5, 0.0))
        moved = await _first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: pv.position.north_m - start.position.north_m > 3.0, 15.0,
        )
        # The 3 m north take about 3.3 s. ArduCopter GUIDED's jerk-limited shaping is at the
        # command by then (docs/stub.md, "Velocity response": 1.92 m/s of a 2 m/s step after
        # 2 s, 1.96 after 3 s on SITL 4.6.2). PX4 OFFBOARD's velocity PID against the SIH drag
        # is not: 1.49 m/s after 2 s, 1.55 after 3 s of a 2 m/s step on SITL (the stub 1.41
        # and 1.62 after 5 s), about 77 % of the command, so 1.15 / -0.77 m/s here. Neither 0
        # (the setpoint ignored) nor, on PX4, the command itself (an ideal response).
        share = 1.0 if autopilot == "ardupilot" else 0.77
        assert moved.velocity.north_m_s == pytest.approx(1.5 * share, abs=0.1)
        assert moved.velocity.east_m_s == pytest.approx(-1.0 * share, abs=0.1)
        # either way along the commanded direction (both act on the horizontal velocity error
        # as one vector, from rest)
        assert math.atan2(moved.velocity.east_m_s, moved.velocity.north_m_s) == pytest.approx(
            math.atan2(-1.0, 1.5), abs=0.1)
        assert moved.position.east_m < start.position.east_m - 1.5
        await offboard.stop()
        await action.land()
        await _first(telemetry.subscribe_landed_state(), lambda s: int(s) == ON_GROUND, 30.0)
        await action.disarm()
        await _first(telemetry.subscribe_armed(), lambda armed: not armed, 10.0)
    records = stub.truth()
    flown = [r for r in records if r["mode"] in ("OFFBOARD", "GUIDED") and not r["landed"]]
    assert flown
    assert max(math.hypot(r["north_m"], r["east_m"]) for r in records) > 3.0
    assert not records[-1]["armed"] and records[-1]["landed"]
