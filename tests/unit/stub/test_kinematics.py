"""The stub's point-mass model in simulated time: response, limits, ground, takeoff, landing."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_vehicle_stub.kinematics import (
    HOVER,
    KinematicLimits,
    Kinematics,
    MotionCommand,
    VehicleState,
    WindModel,
)

AIRBORNE = VehicleState(down_m=-10.0, on_ground=False)


def fly(kin: Kinematics, command: MotionCommand, duration_s: float, dt_s: float = 0.01,
        motors_on: bool = True) -> list[VehicleState]:
    states = []
    for _ in range(round(duration_s / dt_s)):
        states.append(kin.step(command, dt_s, motors_on))
    return states


def test_velocity_follows_a_first_order_lag():
    limits = KinematicLimits(velocity_tau_s=0.3, max_accel_m_s2=100.0)
    kin = Kinematics(limits, state=AIRBORNE)
    fly(kin, MotionCommand(velocity_ned_m_s=(1.0, 0.0, 0.0)), 0.3)
    assert kin.state.vn_m_s == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)
    fly(kin, MotionCommand(velocity_ned_m_s=(1.0, 0.0, 0.0)), 1.5)
    assert kin.state.vn_m_s == pytest.approx(1.0, abs=0.01)
    # p_dot = u: position grows with the velocity actually flown
    assert kin.state.north_m == pytest.approx(1.8 - 0.3 * (1 - math.exp(-6.0)), abs=0.02)


def test_acceleration_is_limited():
    limits = KinematicLimits(max_accel_m_s2=2.0)
    kin = Kinematics(limits, state=AIRBORNE)
    states = fly(kin, MotionCommand(velocity_ned_m_s=(10.0, 0.0, 0.0)), 1.0)
    speeds = [0.0] + [s.vn_m_s for s in states]
    assert max(b - a for a, b in itertools.pairwise(speeds)) <= 2.0 * 0.01 + 1e-9
    assert kin.state.vn_m_s == pytest.approx(2.0, abs=0.01)


def test_speed_limits_horizontal_up_and_down():
    limits = KinematicLimits(max_speed_xy_m_s=5.0, max_speed_up_m_s=2.0,
                             max_speed_down_m_s=1.0)
    kin = Kinematics(limits, state=VehicleState(down_m=-100.0, on_ground=False))
    fly(kin, MotionCommand(velocity_ned_m_s=(30.0, 40.0, -10.0)), 10.0)
    s = kin.state
    assert math.hypot(s.vn_m_s, s.ve_m_s) == pytest.approx(5.0, abs=1e-3)
    assert s.vn_m_s / s.ve_m_s == pytest.approx(0.75)  # direction kept
    assert s.vd_m_s == pytest.approx(-2.0, abs=1e-3)
    fly(kin, MotionCommand(velocity_ned_m_s=(0.0, 0.0, 10.0)), 10.0)
    assert kin.state.vd_m_s == pytest.approx(1.0, abs=1e-3)


def test_yaw_rate_limit_and_yaw_target():
    limits = KinematicLimits(max_yaw_rate_rad_s=1.0)
    kin = Kinematics(limits, state=AIRBORNE)
    fly(kin, MotionCommand(yaw_rate_rad_s=5.0), 2.0)
    assert kin.state.yaw_rate_rad_s == pytest.approx(1.0, abs=1e-3)
    fly(kin, MotionCommand(yaw_rad=-2.0), 8.0)
    assert kin.state.yaw_rad == pytest.approx(-2.0, abs=0.01)
    assert -math.pi <= kin.state.yaw_rad < math.pi


def test_on_the_ground_it_neither_sinks_nor_slides():
    kin = Kinematics()
    fly(kin, MotionCommand(velocity_ned_m_s=(3.0, 0.0, 1.0)), 2.0)
    s = kin.state
    assert (s.north_m, s.east_m, s.down_m) == (0.0, 0.0, 0.0)
    assert s.landed


def test_takeoff_and_landing():
    kin = Kinematics(KinematicLimits(max_speed_up_m_s=3.0, max_speed_down_m_s=1.5))
    fly(kin, MotionCommand(position_ned_m=(0.0, 0.0, -10.0)), 10.0)
    assert kin.state.down_m == pytest.approx(-10.0, abs=0.05)
    assert not kin.state.on_ground and not kin.state.landed
    states = fly(kin, MotionCommand(velocity_ned_m_s=(0.0, 0.0, 1.0)), 12.0)
    assert kin.state.landed and kin.state.down_m == 0.0
    assert all(s.down_m <= 0.0 for s in states)
    touchdown = next(i for i, s in enumerate(states) if s.on_ground)
    assert touchdown * 0.01 == pytest.approx(10.0 + 0.3, abs=0.3)  # 10 m at 1 m/s (+ lag)


def test_motors_off_in_the_air_falls_to_the_ground():
    kin = Kinematics(state=AIRBORNE)
    fly(kin, HOVER, 5.0, motors_on=False)
    assert kin.state.landed


def test_position_target_reached_without_big_overshoot():
    kin = Kinematics(state=AIRBORNE)
    states = fly(kin, MotionCommand(position_ned_m=(20.0, -5.0, -10.0)), 15.0)
    assert kin.state.north_m == pytest.approx(20.0, abs=0.05)
    assert kin.state.east_m == pytest.approx(-5.0, abs=0.05)
    assert max(s.north_m for s in states) < 20.5


def test_wind_is_seeded_and_off_by_default():
    still = Kinematics(state=AIRBORNE)
    fly(still, HOVER, 5.0)
    assert (still.state.north_m, still.state.east_m) == (0.0, 0.0)
    runs = []
    for _ in range(2):
        kin = Kinematics(wind=WindModel(3.0, seed=7), state=AIRBORNE)
        fly(kin, HOVER, 5.0)
        runs.append(kin.state)
    assert runs[0] == runs[1]
    assert math.hypot(runs[0].north_m, runs[0].east_m) > 5.0  # it drifts with the wind


def test_bad_dt_is_refused():
    kin = Kinematics()
    with pytest.raises(ValueError, match="dt_s"):
        kin.step(HOVER, math.nan, True)
    with pytest.raises(ValueError, match="limit"):
        KinematicLimits(max_accel_m_s2=0.0)


@settings(max_examples=60, deadline=None)
@given(
    vn=st.floats(-50, 50), ve=st.floats(-50, 50), vd=st.floats(-50, 50),
    dt_s=st.floats(0.001, 0.5),
)
def test_limits_hold_for_any_command(vn, ve, vd, dt_s):
    limits = KinematicLimits()
    kin = Kinematics(limits, state=AIRBORNE)
    for _ in range(20):
        s = kin.step(MotionCommand(velocity_ned_m_s=(vn, ve, vd)), dt_s, True)
        assert math.hypot(s.vn_m_s, s.ve_m_s) <= limits.max_speed_xy_m_s + 1e-6
        assert -limits.max_speed_up_m_s - 1e-6 <= s.vd_m_s <= limits.max_speed_down_m_s + 1e-6
        assert s.down_m <= 0.0
