"""Stub conformance with raw pymavlink: telemetry, own origin, streams, readiness, commands."""

from __future__ import annotations

import math

import pytest

from tests.integration.stub.stubproc import (
    AP_GUIDED,
    PX4_LAND,
    PX4_LOITER,
    PX4_RTL,
    PX4_TAKEOFF,
    M,
    stub_args,
)

pytestmark = pytest.mark.integration


def test_px4_heartbeat_and_telemetry_about_its_own_home(stubs, clients, unused_udp_port_factory):
    homes = [(42.0, 12.0, 10.0), (42.001, 12.002, 20.0)]
    links = []
    for sysid, (lat, lon, alt) in enumerate(homes, start=1):
        port = unused_udp_port_factory()
        client = clients(port, target_system=sysid)
        stubs([*stub_args(port, home=f"{lat},{lon},{alt}"), "--sysid", str(sysid)])
        links.append(client)
    for (lat, lon, alt), client in zip(homes, links, strict=True):
        hb = client.first_heartbeat()
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
        assert hb.custom_mode == PX4_LOITER
        assert hb.get_srcComponent() == 1
        client.wait_ready()
        gpi = client.wait("GLOBAL_POSITION_INT")
        assert gpi.lat == round(lat * 1e7) and gpi.lon == round(lon * 1e7)
        assert gpi.alt == round(alt * 1000) and gpi.relative_alt == 0
        lpn = client.wait("LOCAL_POSITION_NED")
        assert (lpn.x, lpn.y, lpn.z) == (0.0, 0.0, 0.0)  # relative to ITS OWN origin
        # PX4 sends GPS_GLOBAL_ORIGIN once when its EKF sets the origin: ask for it again
        assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN) == 0
        origin = client.wait("GPS_GLOBAL_ORIGIN")
        assert (origin.latitude, origin.longitude, origin.altitude) == (
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000))
        home = client.wait("HOME_POSITION")
        assert home.altitude == round(alt * 1000)
        for msg_type in ("ATTITUDE", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "SYSTEM_TIME"):
            client.wait(msg_type)
        ess = client.wait("EXTENDED_SYS_STATE")
        assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_timesync_and_autopilot_version(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs(stub_args(unused_udp_port))
    client.first_heartbeat()
    client.mav.timesync_send(0, 123456789)
    ts = client.wait("TIMESYNC", predicate=lambda m: m.ts1 == 123456789)
    assert ts.tc1 > 0
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    version = client.wait("AUTOPILOT_VERSION")
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT


def _rate_hz(messages: list, msg_type: str) -> float:
    """Rate in simulated time, from the messages' time_boot_ms."""
    times = [m.time_boot_ms for m in messages if m.get_type() == msg_type]
    assert len(times) >= 3, f"too few {msg_type}: {len(times)}"
    return (len(times) - 1) / ((times[-1] - times[0]) / 1000.0)


def test_ardupilot_streams_little_until_asked(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs(stub_args(unused_udp_port, autopilot="ardupilot", speedup=10.0))
    hb = client.first_heartbeat()
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0  # STABILIZE
    client.wait_ready()
    seen = {m.get_type() for m in client.collect(0.5)}  # 5 s simulated
    assert seen <= {"HEARTBEAT", "SYS_STATUS", "STATUSTEXT"}, seen
    assert "LOCAL_POSITION_NED" not in seen
    result = client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                            100_000)
    assert result == M.MAV_RESULT_ACCEPTED
    client.drain()
    rate = _rate_hz(client.collect(0.6), "LOCAL_POSITION_NED")
    assert 8.0 <= rate <= 12.0, rate
    # REQUEST_DATA_STREAM (ArduPilot's own way) turns on the position group
    client.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 1)
    gpi_rate = _rate_hz(client.collect(1.2), "GLOBAL_POSITION_INT")
    assert 3.0 <= gpi_rate <= 5.0, gpi_rate
    # a message the stub does not model cannot be streamed
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD,
                          100_000) == M.MAV_RESULT_UNSUPPORTED


def test_px4_message_intervals_honoured(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs(stub_args(unused_udp_port, speedup=5.0))
    client.wait_ready()
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                          200_000) == 0  # 5 Hz
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                          50_000) == 0  # 20 Hz
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                          -1) == 0  # off
    client.drain()
    messages = client.collect(1.0)  # 5 s simulated
    assert 4.5 <= _rate_hz(messages, "ATTITUDE") <= 5.5
    assert 18.0 <= _rate_hz(messages, "GLOBAL_POSITION_INT") <= 22.0
    assert not [m for m in messages if m.get_type() == "BATTERY_STATUS"]
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -2) == (
        M.MAV_RESULT_DENIED)
    # 0 restores the default (20 Hz for ATTITUDE on PX4)
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0) == 0
    client.drain()
    assert 18.0 <= _rate_hz(client.collect(0.5), "ATTITUDE") <= 22.0
    # REQUEST_MESSAGE answers once, after the ACK
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_BATTERY_STATUS) == 0
    client.wait("BATTERY_STATUS")


@pytest.mark.parametrize(("autopilot", "refused"), [
    ("px4", M.MAV_RESULT_TEMPORARILY_REJECTED), ("ardupilot", M.MAV_RESULT_FAILED),
])
def test_arming_refused_until_the_estimate_is_ready(stubs, clients, unused_udp_port, autopilot,
                                                    refused):
    client = clients(unused_udp_port)
    stubs([*stub_args(unused_udp_port, autopilot=autopilot, speedup=2.0, ready_after_s=4.0),
           "--prearm-after-s", "2"])
    client.first_heartbeat()
    status = client.wait("SYS_STATUS")
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == refused
    client.wait("STATUSTEXT", predicate=lambda m: "Pre" in m.text)
    # disarmed, any mode is accepted, position or not (PX4 UserModeIntention, ArduCopter
    # Copter::set_mode); the arming check decides
    if autopilot == "ardupilot":
        assert client.set_mode_ap(AP_GUIDED) == M.MAV_RESULT_ACCEPTED
        # the pre-arm bit comes before the EKF position; arming in GUIDED needs both
        client.wait("SYS_STATUS", 3.0,
                    lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
                    and not m.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS)
        assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
        client.wait("STATUSTEXT", predicate=lambda m: "Need Position Estimate" in m.text)
    else:
        assert client.set_mode_px4(6) == M.MAV_RESULT_ACCEPTED
        assert client.set_mode_px4(4, 3) == M.MAV_RESULT_ACCEPTED
    client.wait_ready(timeout_s=5.0)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    client.wait_armed(True)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    client.wait_armed(False)


def test_force_arm_before_ready(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs(stub_args(unused_udp_port, speedup=1.0, ready_after_s=30.0))
    client.first_heartbeat()
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == M.MAV_RESULT_ACCEPTED
    client.wait_armed(True)


def test_px4_takeoff_land_rtl_and_command_int(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs([*stub_args(unused_udp_port, speedup=10.0, home="42.0,12.0,100"),
                  "--param", "RTL_RETURN_ALT=8", "--param", "MPC_LAND_SPEED=2"])
    client.wait_ready()
    # disarmed, NAV_TAKEOFF is a mode switch like any other: accepted, the climb waits for arming
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 105.0) == 0
    client.wait_mode(PX4_TAKEOFF)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 105.0) == 0
    client.wait_mode(PX4_LOITER, timeout_s=5.0)  # takeoff complete -> hold
    lpn = client.local_position()
    assert lpn.z == pytest.approx(-5.0, abs=0.35)
    # disarming in the air is refused unless forced
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED
    client.wait_armed(True)
    assert client.command(M.MAV_CMD_GET_HOME_POSITION) == 0
    assert client.wait("HOME_POSITION").altitude == 100_000
    assert client.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == 0
    client.wait("AUTOPILOT_VERSION")
    assert client.command_int(M.MAV_CMD_NAV_LAND) == 0
    client.wait_mode(PX4_LAND)
    client.wait("EXTENDED_SYS_STATE", 10.0,
                lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
    client.wait_armed(False, timeout_s=5.0)  # PX4 disarms itself after landing
    assert client.command_int(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    client.wait_mode(PX4_RTL)
    # Commander's decoding: an unknown main mode, or no flag at all, changes nothing (ACCEPTED)
    assert client.command(M.MAV_CMD_DO_SET_MODE, 1, 42) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_DO_SET_MODE, 0, 4, 3) == M.MAV_RESULT_ACCEPTED
    client.wait_mode(PX4_RTL)
    assert client.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4) == (  # AUTO.MISSION: not modelled
        M.MAV_RESULT_TEMPORARILY_REJECTED)
    assert client.command(M.MAV_CMD_DO_FENCE_ENABLE, 1) == M.MAV_RESULT_UNSUPPORTED
    assert client.command_int(M.MAV_CMD_DO_SET_MODE, 1, 4, 3) == 0
    # SET_MODE (the message) becomes a DO_SET_MODE in PX4, answered as command 176
    client.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3 << 16)
    ack = client.wait("COMMAND_ACK", predicate=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == 0
    client.wait_mode(3 << 16)
    assert stub.alive()


def test_ardupilot_takeoff_needs_guided_and_rtl_lands(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs([*stub_args(unused_udp_port, autopilot="ardupilot", speedup=10.0),
                  "--param", "RTL_ALT=600", "--param", "LAND_SPEED=150"])
    client.wait_ready()
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                          100_000) == 0
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0) == M.MAV_RESULT_FAILED
    assert client.set_mode_ap(AP_GUIDED) == 0
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0) == 0
    client.local_position(timeout_s=5.0, predicate=lambda m: m.z < -3.8)
    client.position(20.0, 0.0, -4.0)
    client.local_position(timeout_s=8.0, predicate=lambda m: m.x > 19.0)
    assert client.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    client.wait_mode(6)
    client.local_position(timeout_s=10.0, predicate=lambda m: abs(m.x) < 0.6 and m.z < -5.5)
    client.wait_armed(False, timeout_s=10.0)  # landed at home and disarmed
    records = stub.truth()
    assert records[-1]["landed"] and abs(records[-1]["north_m"]) < 0.6
    assert max(-r["down_m"] for r in records) == pytest.approx(6.0, abs=0.4)
