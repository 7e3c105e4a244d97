"""Telemetry -> mission-frame state: two vehicles at different homes agree on where things are."""

from __future__ import annotations

import math

import pytest

from companion.vehicle.autopilot import Autopilot, FlightMode
from companion.vehicle.telemetry import LandedState, TelemetryTracker
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.mavlink import MAVLinkMessage, mavlink2

ORIGIN = GeoPoint(42.0, 12.0, 100.0)
EARTH_R_M = 6_371_000.0


def offset(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    """A spherical-earth offset, independent of the code under test (good to ~0.5 % over 1 km)."""
    dlat = math.degrees(north_m / EARTH_R_M)
    dlon = math.degrees(east_m / (EARTH_R_M * math.cos(math.radians(lat_deg))))
    return lat_deg + dlat, lon_deg + dlon


def gpi(lat_deg: float, lon_deg: float, alt_m: float, rel_m: float, *,
        vn_cm_s: int = 0, ve_cm_s: int = 0, vd_cm_s: int = 0) -> MAVLinkMessage:
    return mavlink2.MAVLink_global_position_int_message(
        1000, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1000), round(rel_m * 1000),
        vn_cm_s, ve_cm_s, vd_cm_s, 0,
    )


def heartbeat(autopilot: int, custom_mode: int, armed: bool) -> MAVLinkMessage:
    return mavlink2.MAVLink_heartbeat_message(2, autopilot, 129 if armed else 1, custom_mode, 4, 3)


def test_two_vehicles_with_different_homes_agree_on_mission_positions() -> None:
    plane = LocalTangentPlane(ORIGIN)
    a, b = TelemetryTracker(plane), TelemetryTracker(plane)
    # Vehicle A's home is 50 m east of the origin, B's is 200 m north. Each has its own EKF
    # origin at its home, so their LOCAL_POSITION_NED values for one spot differ by 200+ m.
    home_a = offset(ORIGIN.lat_deg, ORIGIN.lon_deg, 0.0, 50.0)
    home_b = offset(ORIGIN.lat_deg, ORIGIN.lon_deg, 200.0, 0.0)
    spot = offset(ORIGIN.lat_deg, ORIGIN.lon_deg, 100.0, 100.0)  # both fly to the same spot
    a.on_global_position_int(gpi(*spot, 120.0, 20.0), 1.0, 1.0)
    b.on_global_position_int(gpi(*spot, 120.0, 20.0), 1.0, 1.0)
    sa, sb = a.state(1.0), b.state(1.0)
    assert (sa.x_m, sa.y_m, sa.z_m) == pytest.approx((sb.x_m, sb.y_m, sb.z_m), abs=1e-6)
    assert sa.x_m == pytest.approx(100.0, rel=0.01) and sa.y_m == pytest.approx(100.0, rel=0.01)
    assert sa.z_m == pytest.approx(20.0, abs=0.01)
    # And at their homes they are where the plan says their homes are, 206 m apart.
    a.on_global_position_int(gpi(*home_a, 100.0, 0.0), 2.0, 2.0)
    b.on_global_position_int(gpi(*home_b, 100.0, 0.0), 2.0, 2.0)
    sa, sb = a.state(2.0), b.state(2.0)
    assert (sa.x_m, sa.y_m) == pytest.approx((50.0, 0.0), abs=0.3)
    assert (sb.x_m, sb.y_m) == pytest.approx((0.0, 200.0), abs=1.0)
    assert math.dist((sa.x_m, sa.y_m), (sb.x_m, sb.y_m)) == pytest.approx(math.hypot(50, 200),
                                                                          rel=0.01)


def test_local_position_ned_is_never_used() -> None:
    # The adapter ignores LOCAL_POSITION_NED; the tracker has no handler for it at all.
    assert not hasattr(TelemetryTracker, "on_local_position_ned")


def test_velocity_ned_cm_s_becomes_enu_m_s() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_global_position_int(gpi(42.0, 12.0, 100.0, 0.0, vn_cm_s=150, ve_cm_s=-250, vd_cm_s=50),
                             1.0, 1.0)
    s = t.state(1.0)
    assert (s.vx_m_s, s.vy_m_s, s.vz_m_s) == pytest.approx((-2.5, 1.5, -0.5))


def test_yaw_from_attitude_is_enu() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    # NED yaw 0 = facing north = ENU yaw +pi/2; NED yaw rate +0.1 (clockwise) = ENU -0.1.
    t.on_attitude(mavlink2.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1), 1.0)
    s = t.state(1.0)
    assert s.yaw_rad == pytest.approx(math.pi / 2)
    assert s.omega_rad_s == pytest.approx(-0.1)
    t.on_attitude(mavlink2.MAVLink_attitude_message(0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0), 2.0)
    assert t.state(2.0).yaw_rad == pytest.approx(0.0)  # facing east


def test_heartbeat_gives_autopilot_mode_and_armed() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_heartbeat(heartbeat(3, 4, True), 0.0)
    s = t.state(0.0)
    assert (s.autopilot, s.mode, s.armed) == (Autopilot.ARDUPILOT, FlightMode.OFFBOARD, True)
    t.on_heartbeat(heartbeat(12, 50593792, False), 1.0)
    s = t.state(1.0)
    assert (s.autopilot, s.mode, s.armed) == (Autopilot.PX4, FlightMode.HOLD, False)
    # A GCS heartbeat (autopilot INVALID) changes nothing.
    t.on_heartbeat(heartbeat(8, 0, False), 2.0)
    assert t.state(2.0).autopilot is Autopilot.PX4


def test_battery_and_landed_state() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_sys_status(mavlink2.MAVLink_sys_status_message(0, 0, 0, 0, 15800, 100, 73, 0, 0, 0, 0,
                                                        0, 0), 0.0)
    t.on_extended_sys_state(mavlink2.MAVLink_extended_sys_state_message(0, 2), 0.0)
    s = t.state(0.0)
    assert s.battery_remaining_frac == pytest.approx(0.73)
    assert s.battery_voltage_v == pytest.approx(15.8)
    assert s.landed_state is LandedState.IN_AIR and s.in_air


def test_malformed_position_is_dropped_and_the_last_good_one_kept() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_global_position_int(gpi(42.0, 12.0, 100.0, 0.0), 1.0, 1.0)
    bad = gpi(42.0, 12.0, 100.0, 0.0)
    bad.lat = 1_900_000_000  # 190 degrees
    t.on_global_position_int(bad, 2.0, 2.0)
    assert t.dropped == 1
    assert t.state(2.0).position_time_s == 1.0
    nan_att = mavlink2.MAVLink_attitude_message(0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0)
    t.on_attitude(nan_att, 3.0)
    assert t.dropped == 2 and math.isfinite(t.state(3.0).yaw_rad)


def ready_tracker(autopilot: int = 12) -> TelemetryTracker:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_heartbeat(heartbeat(autopilot, 0, False), 0.0)
    t.on_global_position_int(gpi(42.0, 12.0, 100.0, 0.0), 0.0, 10.0)
    healthy = 1 | 2 | 4 | 8 | 32 | 2097152 | 268435456
    t.on_sys_status(mavlink2.MAVLink_sys_status_message(healthy, healthy, healthy, 0, 0, 0, 100,
                                                        0, 0, 0, 0, 0, 0), 0.0)
    t.on_gps_raw_int(mavlink2.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 0, 0, 0, 0, 10), 0.0)
    t.on_home_position(mavlink2.MAVLink_home_position_message(
        420000000, 120000000, 100000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0), 0.0)
    return t


def test_ready_when_everything_is_there() -> None:
    r = ready_tracker().readiness(10.5)
    assert r.ready, r.reasons


def test_not_ready_says_why() -> None:
    fresh = TelemetryTracker(LocalTangentPlane(ORIGIN)).readiness(0.0)
    assert not fresh.ready
    text = str(fresh)
    assert "HEARTBEAT" in text and "position" in text and "SYS_STATUS" in text and "home" in text

    t = ready_tracker()
    t.on_gps_raw_int(mavlink2.MAVLink_gps_raw_int_message(0, 1, 0, 0, 0, 0, 0, 0, 0, 3), 0.0)
    t.sensors_health &= ~32
    r = t.readiness(10.5)
    assert any("GPS fix type 1" in x for x in r.reasons)
    assert any("GPS unhealthy" in x for x in r.reasons)

    stale = ready_tracker().readiness(20.0)
    assert any("older" in x for x in stale.reasons)


def test_ardupilot_ekf_without_absolute_position_is_not_ready() -> None:
    t = ready_tracker(autopilot=3)
    t.on_ekf_status_report(mavlink2.MAVLink_ekf_status_report_message(1 | 2 | 8, 0, 0, 0, 0, 0),
                           0.0)
    r = t.readiness(10.5)
    assert any("EKF" in x for x in r.reasons)
    t.on_ekf_status_report(mavlink2.MAVLink_ekf_status_report_message(1 | 2 | 4 | 8 | 16 | 32,
                                                                      0, 0, 0, 0, 0), 0.0)
    assert t.readiness(10.5).ready


def test_home_altitude_falls_back_to_position_minus_relative_altitude() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_global_position_int(gpi(42.0, 12.0, 130.0, 25.0), 1.0, 1.0)
    assert t.home_alt_m == pytest.approx(105.0)
