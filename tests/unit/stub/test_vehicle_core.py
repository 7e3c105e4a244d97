"""VehicleCore rules in simulated time (no sockets, no processes): mode encodings, the PX4
offboard signal and loss actions, modes while disarmed, heights above sea level and home, boot
timing, ArduCopter take-off and GUID_TIMEOUT, auto-disarm, retried commands, stream rates."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sim_vehicle_stub.personality import px4_custom_mode
from sim_vehicle_stub.vehicle import StubConfig, VehicleCore
from swarmcore.geodesy import GeoPoint
from swarmcore.mavlink import mavlink2
from tests.unit.stub.gcs import command, wire

M = mavlink2



def core(autopilot: str = "px4", **params: float) -> VehicleCore:
    return VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), autopilot=autopilot,
                                  ready_after_s=0.0, params=params), now_s=0.0)



def velocity(c: VehicleCore, now_s: float, vn: float, ve: float, vd: float) -> None:
    c.handle(wire(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0)), now_s)


def run(c: VehicleCore, start_s: float, end_s: float, dt_s: float = 0.05,
        each: object = None) -> float:
    t = start_s
    while t < end_s - 1e-9:
        t += dt_s
        if callable(each):
            each(t)
        c.step(t)
    return t


def test_heartbeat_custom_modes():
    px4 = core("px4")
    hb = px4.message("HEARTBEAT", 0.0)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == px4_custom_mode(4, 3) == (4 << 16) | (3 << 24)
    assert px4_custom_mode(6) == 393216
    ap = core("ardupilot")
    assert ap.message("HEARTBEAT", 0.0).custom_mode == 0  # STABILIZE
    assert command(ap, 0.1, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert ap.message("HEARTBEAT", 0.1).custom_mode == 4  # GUIDED


def test_px4_offboard_needs_one_setpoint_within_com_of_loss_t():
    """PX4 (offboardCheck.cpp): one setpoint newer than COM_OF_LOSS_T makes OFFBOARD available,
    even one sent just before the command; an older one (or none) is TEMPORARILY_REJECTED."""
    c = core("px4")
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 0.1, M.MAV_CMD_DO_SET_MODE, 1, 6) == M.MAV_RESULT_TEMPORARILY_REJECTED
    velocity(c, 0.2, 0, 0, 0)
    assert command(c, 1.2, M.MAV_CMD_DO_SET_MODE, 1, 6) == M.MAV_RESULT_TEMPORARILY_REJECTED
    velocity(c, 2.0, 0, 0, -1.0)
    assert command(c, 2.0, M.MAV_CMD_DO_SET_MODE, 1, 6) == M.MAV_RESULT_ACCEPTED
    assert c.vehicle.mode.name == "OFFBOARD"
    velocity(c, 2.0, 0, 0, -1.0)
    run(c, 2.0, 2.9)
    assert c.vehicle.state.down_m < -0.2  # it follows the setpoint


def test_px4_offboard_loss_goes_to_rtl_after_about_1_3_s():
    """Measured on PX4 SITL, default parameters, no RC: AUTO.RTL 1.1-1.5 s after the last
    setpoint (COM_OF_LOSS_T 1 s, COM_OBL_RC_ACT 0 -> Position, impossible without RC)."""
    c = core("px4")
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    velocity(c, 0.0, 0, 0, -2.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 6) == 0
    t = run(c, 0.0, 3.0, dt_s=0.05, each=lambda t: velocity(c, t, 0, 0, -2.0))
    last_setpoint_s = t
    t = run(c, t, last_setpoint_s + 1.2)
    assert c.vehicle.mode.name == "OFFBOARD"
    run(c, t, last_setpoint_s + 1.4)
    assert c.vehicle.mode.name == "AUTO.RTL"


@pytest.mark.parametrize(("action", "mode", "armed"), [
    (5, "AUTO.LOITER", True), (4, "AUTO.LAND", True), (3, "AUTO.RTL", True),
    (7, "OFFBOARD", False),
])
def test_px4_offboard_loss_action_is_com_obl_rc_act(action, mode, armed):
    c = core("px4", COM_OBL_RC_ACT=action, COM_OF_LOSS_T=0.5)
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    velocity(c, 0.0, 0, 0, -2.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 6) == 0
    t = run(c, 0.0, 3.0, dt_s=0.05, each=lambda t: velocity(c, t, 0, 0, -2.0))
    run(c, t, t + 0.5 + 0.3 + 0.1)
    assert (c.vehicle.mode.name, c.vehicle.armed) == (mode, armed)


def test_px4_accepts_any_mode_while_disarmed_and_checks_at_arming():
    """UserModeIntention::change: always allowed while disarmed; arming in OFFBOARD then needs
    the offboard signal (modeCheck.cpp "No offboard signal")."""
    c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), ready_after_s=5.0), now_s=0.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 6) == 0  # no estimate, no setpoint
    assert c.vehicle.mode.name == "OFFBOARD"
    assert command(c, 6.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == (
        M.MAV_RESULT_TEMPORARILY_REJECTED)
    velocity(c, 6.0, 0, 0, 0)
    assert command(c, 6.1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0


def test_px4_set_mode_decoding_follows_commander():
    c = core("px4")
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 42) == 0  # unknown main mode: no change
    assert c.vehicle.mode.name == "AUTO.LOITER"
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4, 9) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4, 0) == (
        M.MAV_RESULT_TEMPORARILY_REJECTED)  # AUTO alone is AUTO.MISSION: not modelled
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                   | M.MAV_MODE_FLAG_GUIDED_ENABLED) == 0
    assert c.vehicle.mode.name == "POSCTL"
    replies = c.handle(wire(M.MAVLink_set_mode_message(1, 1, 6 << 16)), 0.1)
    (ack,) = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    assert (ack.command, ack.result) == (M.MAV_CMD_DO_SET_MODE, 0)  # PX4 acks SET_MODE as 176
    assert c.vehicle.mode.name == "OFFBOARD"


def test_px4_double_set_mode_ack_of_the_measured_build():
    c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), ready_after_s=0.0,
                               px4_set_mode_double_ack=True), now_s=0.0)
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    replies = c.handle(wire(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)), 0.1)
    acks = [int(r.result) for r in replies if r.get_type() == "COMMAND_ACK"]
    assert acks == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED]


def test_ardupilot_guided_timeout_is_a_parameter():
    c = core("ardupilot", GUID_TIMEOUT=1.5)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == 0
    t = run(c, 0.0, 6.0)
    assert c.vehicle.state.down_m == pytest.approx(-5.0, abs=0.3)
    velocity(c, t, 2.0, 0.0, 0.0)
    t = run(c, t, t + 1.4)
    assert 1.5 < c.vehicle.state.vn_m_s < 2.0  # on its jerk-limited way to 2 m/s
    t = run(c, t, t + 3.0)  # timed out at 1.5 s; the jerk-limited braking takes about 2 s
    assert abs(c.vehicle.state.vn_m_s) < 0.05
    assert c.vehicle.mode.name == "GUIDED"


def test_a_retried_command_is_executed_again():
    """Neither autopilot de-duplicates COMMAND_LONG retries (confirmation > 0)."""
    c = core("px4")
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 3) == 0
    assert command(c, 0.5, M.MAV_CMD_DO_SET_MODE, 1, 3, confirmation=1) == 0
    assert c.counters.commands_executed == 2
    # a retry re-executes even when the vehicle moved on in between: the retried mode wins
    assert command(c, 0.6, M.MAV_CMD_DO_SET_MODE, 1, 4, 3) == 0
    assert c.vehicle.mode.name == "AUTO.LOITER"
    assert command(c, 0.7, M.MAV_CMD_DO_SET_MODE, 1, 3, confirmation=2) == 0
    assert c.vehicle.mode.name == "POSCTL"
    assert c.counters.commands_executed == 4


def test_stream_rates_in_simulated_time():
    c = core("px4")
    counts: dict[str, int] = {}
    t = 0.0
    while t < 10.0 - 1e-9:
        t += 0.01
        c.step(t)
        for msg in c.telemetry_due(t):
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    assert counts["HEARTBEAT"] == pytest.approx(10, abs=1)
    assert counts["ATTITUDE"] == pytest.approx(200, abs=2)
    assert counts["GLOBAL_POSITION_INT"] == pytest.approx(100, abs=2)


def test_message_for_another_system_is_dropped_and_counted():
    c = core("px4")
    msg = wire(M.MAVLink_command_long_message(9, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0,
                                              0, 0, 0, 0))
    assert c.handle(msg, 0.0) == []
    assert c.counters.wrong_target == 1 and not c.vehicle.armed


def test_gps_noise_is_off_by_default_and_seeded_when_on():
    quiet = core("px4")
    run(quiet, 0.0, 2.0)
    assert quiet.vehicle.reported_position_ned_m() == quiet.vehicle.state.position_ned_m

    def noisy_run(seed: int) -> list[tuple[float, float, float]]:
        c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), ready_after_s=0.0,
                                   gps_noise_m=1.0, gps_seed=seed), now_s=0.0)
        out = []
        for i in range(1, 200):
            c.step(i * 0.05)
            out.append(c.vehicle.reported_position_ned_m())
        return out

    a, b = noisy_run(3), noisy_run(3)
    assert a == b
    assert a != noisy_run(4)
    assert max(abs(n) for n, _, _ in a) > 0.05
    assert max(abs(n) for n, _, _ in a) < 6.0  # sigma 1 m: bounded


SITE = GeoPoint(42.6285, 13.2863, 950.0)  # the paper's area, about 950 m above sea level


def _site_core(autopilot: str) -> VehicleCore:
    return VehicleCore(StubConfig(home=SITE, autopilot=autopilot, ready_after_s=0.0),
                       now_s=0.0)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_heights_above_sea_level_and_above_home(autopilot):
    """GLOBAL_POSITION_INT.alt and HOME_POSITION.altitude are above mean sea level (mm),
    relative_alt above home, GPS_GLOBAL_ORIGIN the EKF origin, LOCAL_POSITION_NED about it."""
    c = _site_core(autopilot)
    if autopilot == "px4":
        assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 970.0) == 0
    else:
        assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
        assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20.0) == 0
    run(c, 0.0, 15.0)
    height = -c.vehicle.state.down_m
    assert height == pytest.approx(20.0, abs=0.35)
    gpi = c.message("GLOBAL_POSITION_INT", 15.0)
    assert gpi.alt == pytest.approx((950.0 + height) * 1000, abs=2)
    assert gpi.relative_alt == pytest.approx(height * 1000, abs=2)
    assert c.message("HOME_POSITION", 15.0).altitude == 950_000
    origin = c.message("GPS_GLOBAL_ORIGIN", 15.0)
    assert (origin.latitude, origin.longitude, origin.altitude) == (426285000, 132863000, 950_000)
    assert c.message("LOCAL_POSITION_NED", 15.0).z == pytest.approx(-height, abs=1e-3)


def test_altitude_has_no_curvature_term_far_from_the_origin():
    """The autopilots' altitude is the origin's minus the EKF's down: flat, even 10 km away."""
    c = _site_core("px4")
    kin = c.vehicle.kin
    kin.state = replace(kin.state, north_m=10_000.0, east_m=-3_000.0, down_m=-20.0,
                        on_ground=False)
    gpi = c.message("GLOBAL_POSITION_INT", 1.0)
    assert gpi.alt == 970_000 and gpi.relative_alt == 20_000
    assert gpi.lat > 426285000 + 800_000  # about 0.09 degrees north


def test_home_moves_to_where_the_vehicle_arms_the_origin_does_not():
    c = _site_core("ardupilot")
    kin = c.vehicle.kin
    kin.state = replace(kin.state, north_m=120.0, east_m=40.0)  # landed elsewhere
    assert command(c, 1.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 1.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    home = c.message("HOME_POSITION", 1.0)
    assert (home.x, home.y, home.z) == (120.0, 40.0, 0.0)
    assert home.latitude > 426285000 and home.altitude == 950_000
    assert c.message("GPS_GLOBAL_ORIGIN", 1.0).latitude == 426285000
    assert c.message("LOCAL_POSITION_NED", 1.0).x == pytest.approx(120.0)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_origin_and_home_are_announced_when_set(autopilot):
    """ArduPilot (AP_AHRS::set_home) sends HOME_POSITION and GPS_GLOBAL_ORIGIN whenever home is
    set (first position, arming); PX4 sends GPS_GLOBAL_ORIGIN when its origin changes only."""
    c = VehicleCore(StubConfig(home=SITE, autopilot=autopilot, ready_after_s=2.0), now_s=0.0)
    sent: list[str] = []
    t = 0.0
    while t < 12.0 - 1e-9:
        t += 0.05
        sent += [m.get_type() for m in c.step(t) + c.telemetry_due(t)]
    assert sent.count("GPS_GLOBAL_ORIGIN") == 1
    assert command(c, t, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN) == 0
    if autopilot == "ardupilot":
        assert sent.count("HOME_POSITION") == 1
        assert command(c, t, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert {m.get_type() for m in c.step(t + 0.05)} >= {"HOME_POSITION", "GPS_GLOBAL_ORIGIN"}


def _prearm_bit(c: VehicleCore, now_s: float) -> bool:
    return bool(c.message("SYS_STATUS", now_s).onboard_control_sensors_health
                & M.MAV_SYS_STATUS_PREARM_CHECK)


def test_ardupilot_boot_timing_defaults_are_the_measured_ones():
    """ArduCopter SITL 4.7-dev at 1x: the pre-arm bit ~18 s before the EKF's absolute position;
    arming in GUIDED needs both (~40 s after boot); STABILIZE needs only the pre-arm checks."""
    c = VehicleCore(StubConfig(home=SITE, autopilot="ardupilot"), now_s=0.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0  # disarmed: GUIDED accepted
    assert not _prearm_bit(c, 21.0)
    assert command(c, 21.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert _prearm_bit(c, 23.0) and not c.vehicle.ready(23.0)
    assert command(c, 23.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    # forcing (2989) skips the pre-arm checks, not the mandatory position check of GUIDED
    assert command(c, 23.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989) == M.MAV_RESULT_FAILED
    assert command(c, 23.0, M.MAV_CMD_DO_SET_MODE, 1, 0) == 0  # STABILIZE
    assert command(c, 23.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 23.5, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
    assert command(c, 23.5, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 39.5, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert command(c, 40.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0


def test_boot_timing_is_configurable():
    c = VehicleCore(StubConfig(home=SITE, autopilot="ardupilot", ready_after_s=3.0,
                               prearm_after_s=1.0), now_s=0.0)
    assert not _prearm_bit(c, 0.5) and _prearm_bit(c, 1.0) and c.vehicle.ready(3.0)
    px4 = VehicleCore(StubConfig(home=SITE), now_s=0.0)
    assert not _prearm_bit(px4, 4.9) and _prearm_bit(px4, 5.0)


def test_ardupilot_velocity_target_during_takeoff_ends_it_and_is_followed():
    """mode_guided.cpp: set_velaccel switches the sub-mode from TakeOff to VelAccel."""
    c = core("ardupilot")
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20.0) == 0
    t = run(c, 0.0, 3.0)
    climbed = -c.vehicle.state.down_m
    assert 3.0 < climbed < 15.0
    t = run(c, t, t + 3.0, each=lambda t: velocity(c, t, 2.0, 0.0, 0.0))
    assert c.vehicle.state.vn_m_s == pytest.approx(2.0, abs=0.05)
    s = c.vehicle.state
    # no more climb once the vertical shaping (WPNAV_ACCEL_Z 1 m/s/s) has stopped it
    assert abs(s.vd_m_s) < 0.05 and -s.down_m < climbed + 4.5


def test_ardupilot_target_while_landed_keeps_it_on_the_ground():
    c = core("ardupilot")
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    run(c, 0.0, 2.0, each=lambda t: velocity(c, t, 0.0, 0.0, -2.0))
    assert c.vehicle.state.on_ground and c.counters.setpoints_ignored > 0


@pytest.mark.parametrize(("autopilot", "mode"), [("ardupilot", 4), ("px4", 3)])
def test_disarms_itself_about_10_s_after_arming_without_a_takeoff(autopilot, mode):
    """ArduCopter motors.cpp auto_disarm_check (DISARM_DELAY 10 s); PX4 COM_DISARM_PRFLT 10 s."""
    c = core(autopilot)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, mode) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    t = run(c, 0.0, 9.8)
    assert c.vehicle.armed
    run(c, t, 10.2)
    assert not c.vehicle.armed


def test_ardupilot_after_guid_timeout_brakes_and_keeps_its_position_in_wind():
    """mode_guided.cpp velaccel_control_run: after GUID_TIMEOUT the velocity target is zeroed and
    the position controller keeps stabilising position (GUID_OPTIONS bit 4 unset by default): the
    vehicle brakes and stays near its stopping point, it does not drift away with the wind."""
    c = VehicleCore(StubConfig(home=SITE, autopilot="ardupilot", ready_after_s=0.0,
                               wind_speed_m_s=2.0, wind_seed=1), now_s=0.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == 0
    t = run(c, 0.0, 10.0)
    velocity(c, t, 3.0, 0.0, 0.0)
    t = run(c, t, t + 5.0)  # 3 s of target, then the stop
    stopped = (c.vehicle.state.north_m, c.vehicle.state.east_m)
    run(c, t, t + 30.0)
    assert math.dist(stopped, (c.vehicle.state.north_m, c.vehicle.state.east_m)) < 4.0
    assert c.vehicle.mode.name == "GUIDED"


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_two_vehicles_launched_15_m_apart_in_elevation(autopilot):
    """Each flies 20 m above its own home: alt differs by the 15 m, relative_alt does not."""
    cores = [VehicleCore(StubConfig(home=GeoPoint(42.6285, 13.2863 + 0.001 * i, 950.0 + 15.0 * i),
                                    autopilot=autopilot, ready_after_s=0.0), now_s=0.0)
             for i in range(2)]
    for c in cores:
        if autopilot == "px4":
            assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            home_alt_m = c.message("HOME_POSITION", 0.0).altitude / 1000.0
            assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0,
                           home_alt_m + 20.0) == 0
        else:
            assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
            assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20.0) == 0
        run(c, 0.0, 15.0)
    low, high = (c.message("GLOBAL_POSITION_INT", 15.0) for c in cores)
    assert low.relative_alt == pytest.approx(20_000, abs=350)
    assert high.relative_alt == pytest.approx(low.relative_alt, abs=50)
    assert high.alt - low.alt == pytest.approx(15_000, abs=50)
