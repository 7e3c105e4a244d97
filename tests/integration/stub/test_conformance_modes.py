"""Stub conformance with raw pymavlink: PX4 OFFBOARD and ArduPilot GUIDED rules, timeouts,
setpoint validation, retried commands, RTL and the low-battery failsafe."""

from __future__ import annotations

import math

import pytest

from tests.integration.stub.stubproc import (
    AP_GUIDED,
    AP_LOITER,
    AP_RTL,
    PX4_LOITER,
    PX4_OFFBOARD,
    PX4_RTL,
    M,
    RawClient,
    stub_args,
)

pytestmark = pytest.mark.integration


def _px4_offboard_airborne(client: RawClient, climb_wall_s: float = 0.4) -> None:
    client.wait_ready()
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    client.stream_velocity(0, 0, 0, wall_s=0.3)  # 3 s simulated of neutral setpoints
    assert client.set_mode_px4(6) == M.MAV_RESULT_ACCEPTED
    client.stream_velocity(0, 0, -2.0, wall_s=climb_wall_s)


def test_px4_offboard_after_one_setpoint_then_rtl_when_the_setpoints_stop(stubs, clients,
                                                                          unused_udp_port):
    """PX4 (measured on SITL; offboardCheck.cpp): one setpoint within COM_OF_LOSS_T, even sent
    just before the command, makes OFFBOARD available; none gives TEMPORARILY_REJECTED. With the
    default COM_OBL_RC_ACT and no RC the vehicle returns (AUTO.RTL) once the setpoints stop."""
    client = clients(unused_udp_port)
    stub = stubs(stub_args(unused_udp_port, speedup=5.0))
    client.wait_ready()
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert client.set_mode_px4(6) == M.MAV_RESULT_TEMPORARILY_REJECTED  # no setpoint yet
    client.velocity(0, 0, -2.0)
    assert client.set_mode_px4(6) == M.MAV_RESULT_ACCEPTED  # one, sent just before
    received = client.stream_velocity(1.0, 0.0, -2.0, wall_s=0.8)  # 4 s simulated
    modes = {m.custom_mode for m in received if m.get_type() == "HEARTBEAT"}
    assert modes == {PX4_OFFBOARD}
    lpn = [m for m in received if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert lpn.z < -4.0 and lpn.x > 2.0
    # PX4 OFFBOARD does not reach the command in 4 s: its velocity PID works against the SIH
    # drag (docs/stub.md, "Velocity response": of a 2 m/s step, 1.55 m/s after 3 s and 1.66
    # after 5 s on SITL, 1.62 after 5 s on the stub; linear, so about 0.78 m/s of this 1 m/s
    # after 4 s). Not 0 (the setpoint ignored) and not 1.0 (an ideal, instant response).
    assert 0.7 < lpn.vx < 0.9, lpn.vx
    client.wait("STATUSTEXT", 1.0, lambda m: "no offboard signal" in m.text)
    client.wait_mode(PX4_RTL, timeout_s=1.0)
    records = stub.truth()
    assert "OFFBOARD" in {r["mode"] for r in records}


def test_px4_offboard_loss_with_com_obl_rc_act_5_holds(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs([*stub_args(unused_udp_port, speedup=5.0), "--param", "COM_OBL_RC_ACT=5"])
    _px4_offboard_airborne(client)
    client.stream_velocity(1.0, 0.0, 0.0, wall_s=0.6)
    client.wait_mode(PX4_LOITER, timeout_s=1.0)
    client.collect(0.3)
    held = client.local_position()
    assert held.x > 1.5  # it stopped where it was, it did not go back
    client.collect(0.3)
    later = client.local_position()
    assert math.dist((held.x, held.y, held.z), (later.x, later.y, later.z)) < 0.1


def test_px4_offboard_body_frame_and_refused_setpoints(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    # a 3 s loss timeout (0.3 s of wall time): a busy test machine does not trip it by accident
    stubs([*stub_args(unused_udp_port, speedup=10.0), "--offboard-loss-s", "3",
           "--param", "COM_OBL_RC_ACT=5"])
    _px4_offboard_airborne(client)
    start = client.local_position()
    # refused: NaN, infinite, too fast, unknown frame, partial mask; none moves the vehicle,
    # and since none counts as a setpoint, the stream is lost and PX4 holds (COM_OBL_RC_ACT 5).
    for _ in range(30):
        client.velocity(math.nan, 0, 0)
        client.velocity(math.inf, 0, 0)
        client.velocity(500.0, 0, 0)
        client.velocity(3.0, 0, 0, frame=M.MAV_FRAME_GLOBAL_INT)
        client.velocity(3.0, 0, 0, mask=3575)  # vx alone (vy, vz ignored): partial
        client.conn.recv_match(blocking=True, timeout=0.01)
    client.wait_mode(PX4_LOITER, timeout_s=1.0)
    held = client.local_position()
    assert math.dist((start.x, start.y), (held.x, held.y)) < 0.5
    # BODY_NED: forward is the heading (yaw 0 -> north)
    client.stream_velocity(0, 0, 0, wall_s=0.2)
    assert client.set_mode_px4(6) == 0
    # 5 s simulated of 2 m/s forward
    received = client.stream_velocity(2.0, 0.0, 0.0, wall_s=0.5, frame=M.MAV_FRAME_BODY_NED)
    lpn = [m for m in received if m.get_type() == "LOCAL_POSITION_NED"][-1]
    # PX4 OFFBOARD's velocity PID against the SIH drag (docs/stub.md, "Velocity response"):
    # 1.62 m/s after 5 s of a 2 m/s command (SITL 1.66; 1.55 after 3 s, 1.81 after 10 s); the
    # setpoint ignored would give 0, an ideal response 2.0
    assert 1.45 < lpn.vx < 1.8, lpn.vx
    assert abs(lpn.vy) < 0.2


def test_ardupilot_guided_velocity_times_out_after_3_s_position_holds(stubs, clients,
                                                                      unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs(stub_args(unused_udp_port, autopilot="ardupilot", speedup=5.0))
    client.wait_ready()
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                          50_000) == 0
    assert client.set_mode_ap(AP_LOITER) == 0
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    client.velocity(0, 0, -2.0)  # outside GUIDED: ignored
    client.collect(0.2)
    assert client.local_position().z == 0.0
    assert client.set_mode_ap(AP_GUIDED) == 0
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == 0
    client.local_position(timeout_s=5.0, predicate=lambda m: m.z < -2.8)
    client.collect(0.2)
    # one velocity target, never repeated: flown for GUID_TIMEOUT (3 s), then a stop
    client.velocity(2.0, 0.0, 0.0)
    moving = client.wait("LOCAL_POSITION_NED", 2.0, lambda m: m.vx > 1.9)
    stopped = client.wait(
        "LOCAL_POSITION_NED", 3.0,
        lambda m: m.time_boot_ms > moving.time_boot_ms + 3500 and abs(m.vx) < 0.05,
    )
    travelled = stopped.x
    # 3 s at 2 m/s (less the spin-up, plus the stopping distance)
    assert 5.0 <= travelled <= 7.5, travelled
    client.collect(0.6)  # 3 s simulated more: still stopped, GUIDED
    assert client.local_position().x == pytest.approx(travelled, abs=0.1)
    hb = client.wait("HEARTBEAT")
    assert hb.custom_mode == AP_GUIDED
    # a position target has no timeout
    client.position(travelled - 4.0, 3.0, -3.0)
    client.collect(1.6)  # 8 s simulated
    lpn = client.local_position()
    assert lpn.x == pytest.approx(travelled - 4.0, abs=0.3)
    assert lpn.y == pytest.approx(3.0, abs=0.3)
    assert stub.alive()


def test_retried_command_is_executed_again(stubs, clients, unused_udp_port):
    """PX4 and ArduPilot execute every COMMAND_LONG, retries (confirmation > 0) included."""
    client = clients(unused_udp_port)
    stub = stubs([*stub_args(unused_udp_port, speedup=5.0), "--truth-rate-hz", "50"])
    client.wait_ready()
    results = [client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, confirmation=c)
               for c in (0, 1, 2)]
    assert results == [0, 0, 0]
    assert client.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == 0
    assert client.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3, confirmation=1) == 0
    client.wait_mode(PX4_LOITER)
    client.collect(0.2)
    assert stub.stop() == 0
    executed = stub.truth()[-1]["commands_executed"]
    assert executed == 5  # arm three times (already armed: accepted again), POSCTL, LOITER


def test_px4_rtl_climbs_returns_and_lands(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs([*stub_args(unused_udp_port, speedup=10.0), "--param", "RTL_RETURN_ALT=12",
                  "--param", "MPC_LAND_SPEED=2", "--offboard-loss-s", "3"])
    _px4_offboard_airborne(client)
    client.stream_velocity(4.0, 3.0, 0.0, wall_s=0.5)  # ~20 m away
    assert client.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    client.wait_mode(PX4_RTL)
    client.wait_armed(False, timeout_s=12.0)
    records = stub.truth()
    rtl = [r for r in records if r["mode"] == "AUTO.RTL"]
    assert max(-r["down_m"] for r in rtl) == pytest.approx(12.0, abs=0.4)
    assert records[-1]["landed"]
    assert math.hypot(records[-1]["north_m"], records[-1]["east_m"]) < 0.6


@pytest.mark.parametrize(("autopilot", "rtl_mode"), [("px4", PX4_RTL), ("ardupilot", AP_RTL)])
def test_low_battery_triggers_rtl(stubs, clients, unused_udp_port, autopilot, rtl_mode):
    client = clients(unused_udp_port)
    # 30 mAh: hovering at ~15 A drains it in seconds of simulated time
    extra = ["--offboard-loss-s", "3"] if autopilot == "px4" else []
    stub = stubs([*stub_args(unused_udp_port, autopilot=autopilot, speedup=10.0),
                  "--battery-mah", "30", *extra])
    client.wait_ready()
    if autopilot == "px4":
        _px4_offboard_airborne(client, climb_wall_s=0.1)
        received = client.stream_velocity(0, 0, 0, wall_s=1.5)
    else:
        assert client.set_mode_ap(AP_GUIDED) == 0
        assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == 0
        received = client.collect(1.0)
    heartbeats = [m for m in received if m.get_type() == "HEARTBEAT"]
    rtl = [m for m in heartbeats if m.custom_mode == rtl_mode]
    assert rtl, [m.custom_mode for m in heartbeats]
    assert rtl[0].system_status == M.MAV_STATE_CRITICAL
    texts = [m.text for m in received if m.get_type() == "STATUSTEXT"]
    assert "Battery low: failsafe" in texts
    entry = next(r for r in stub.truth() if r["mode"] in ("AUTO.RTL", "RTL"))
    threshold = 0.07 if autopilot == "px4" else 0.2
    assert entry["battery_remaining"] <= threshold + 0.01
