"""The stub's velocity step responses against the SITL measurements (docs/stub.md, "Velocity
response"), driven through VehicleCore in simulated time: within 15 % of each figure."""

from __future__ import annotations

import pytest

from sim_vehicle_stub.vehicle import StubConfig, VehicleCore
from swarmcore.geodesy import GeoPoint
from swarmcore.mavlink import mavlink2
from tests.unit.stub.gcs import command, wire

M = mavlink2
RATE_HZ = 10.0
TOLERANCE = 0.15




def velocity(c: VehicleCore, now_s: float, vn: float, ve: float, vd: float) -> None:
    c.handle(wire(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0)), now_s)


def stream(c: VehicleCore, t: float, duration_s: float, vel: tuple[float, float, float],
           physics_hz: float = 50.0) -> tuple[float, list[tuple[float, float, float]]]:
    """Send `vel` at RATE_HZ for duration_s, stepping the physics at physics_hz. Returns the end
    time and (time since the start, north_m, vn_m_s) samples."""
    start = t
    samples = []
    next_sp = t
    for _ in range(round(duration_s * physics_hz)):
        if t >= next_sp - 1e-9:
            velocity(c, t, *vel)
            next_sp += 1.0 / RATE_HZ
        t += 1.0 / physics_hz
        c.step(t)
        s = c.vehicle.state
        samples.append((t - start, s.north_m, s.vn_m_s))
    return t, samples


def at(samples: list[tuple[float, float, float]], time_s: float) -> tuple[float, float, float]:
    return min(samples, key=lambda x: abs(x[0] - time_s))


def airborne_ardupilot() -> tuple[VehicleCore, float]:
    c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), autopilot="ardupilot",
                               ready_after_s=0.0), now_s=0.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20.0) == 0
    t = 0.0
    for _ in range(40 * 50):
        t += 0.02
        c.step(t)
    assert -c.vehicle.state.down_m == pytest.approx(20.0, abs=0.3)
    return c, t


def airborne_px4() -> tuple[VehicleCore, float]:
    c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), autopilot="px4",
                               ready_after_s=0.0), now_s=0.0)
    velocity(c, 0.0, 0.0, 0.0, 0.0)
    assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 6) == 0
    assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    t, _ = stream(c, 0.0, 12.0, (0.0, 0.0, -2.0))
    t, _ = stream(c, t, 15.0, (0.0, 0.0, 0.0))
    s = c.vehicle.state
    assert -s.down_m > 10.0 and abs(s.vn_m_s) < 0.05 and abs(s.vd_m_s) < 0.05
    return c, t


def test_ardupilot_guided_velocity_step_covers_what_sitl_covers():
    """ArduCopter GUIDED, vx 2 m/s for 10 s at 10 Hz: 18.4 m on SITL (the issue's figure;
    this project's own measurement on SITL 4.6.2 is in docs/stub.md)."""
    c, t = airborne_ardupilot()
    north0 = c.vehicle.state.north_m
    t, samples = stream(c, t, 10.0, (2.0, 0.0, 0.0))
    covered_m = c.vehicle.state.north_m - north0
    assert covered_m == pytest.approx(18.4, rel=TOLERANCE)
    # jerk-limited: no jump in the first tenth of a second, 2 m/s reached within 3 s
    assert at(samples, 0.1)[2] < 0.1
    assert at(samples, 3.0)[2] == pytest.approx(2.0, abs=0.05)
    assert max(s[2] for s in samples) < 2.0 * 1.05


def test_px4_offboard_velocity_step_is_as_slow_as_sitl():
    """PX4 OFFBOARD (SIH), a 2 m/s command: 1.2 m/s after 1 s, 1.7 m/s after 5 s on SITL."""
    c, t = airborne_px4()
    t, samples = stream(c, t, 6.0, (2.0, 0.0, 0.0))
    assert at(samples, 1.0)[2] == pytest.approx(1.2, rel=TOLERANCE)
    assert at(samples, 5.0)[2] == pytest.approx(1.7, rel=TOLERANCE)


def test_the_response_parameters_change_it():
    """WPNAV_ACCEL is the shaping's acceleration: half of it, a slower start."""
    fast, t_fast = airborne_ardupilot()
    slow, t_slow = airborne_ardupilot()
    slow.vehicle.params.set_initial("WPNAV_ACCEL", 100.0)
    slow.vehicle.kin.response = slow.vehicle.response_from_params()
    _, fast_samples = stream(fast, t_fast, 2.0, (2.0, 0.0, 0.0))
    _, slow_samples = stream(slow, t_slow, 2.0, (2.0, 0.0, 0.0))
    assert at(slow_samples, 1.0)[2] < at(fast_samples, 1.0)[2] - 0.3


@pytest.mark.parametrize(("autopilot", "measured"), [
    # re-measured on this project's SITL builds (docs/stub.md, "Velocity response")
    ("ardupilot", {1.0: 1.66, 2.0: 4.10, 3.0: 4.83, 5.0: 5.11}),  # ArduCopter 4.6.2
    ("px4", {1.0: 3.07, 2.0: 3.73, 3.0: 3.92, 5.0: 4.17, 10.0: 4.60}),  # PX4 main SIH
])
def test_a_5_m_s_step_as_measured_on_the_sitl_builds(autopilot, measured):
    c, t = airborne_ardupilot() if autopilot == "ardupilot" else airborne_px4()
    _, samples = stream(c, t, 10.0, (5.0, 0.0, 0.0))
    for time_s, speed_m_s in measured.items():
        assert at(samples, time_s)[2] == pytest.approx(speed_m_s, rel=TOLERANCE), time_s


def test_px4_2_m_s_step_distance_as_measured_on_the_sitl_build():
    """PX4 main SIH, re-measured here: 15.5 m in 10 s (1.29 m/s at 1 s, 1.66 m/s at 5 s)."""
    c, t = airborne_px4()
    north0 = c.vehicle.state.north_m
    stream(c, t, 10.0, (2.0, 0.0, 0.0))
    assert c.vehicle.state.north_m - north0 == pytest.approx(15.5, rel=TOLERANCE)
