"""The mission's nominal transitions: wait, take-off, patrol, return, land; and purity."""

from __future__ import annotations

import math

import pytest

from companion.control.types import ControlMode
from companion.mission import MissionConfig, MissionInputs, MissionState, VehicleStatus, step
from swarmcore.wire import CommandKind, MissionCommand, MissionStart, Phase

from .helpers import AIRBORNE, ALT_M, ON_GROUND, PATROL, Runner, eased_s, own, patrolling

CONFIG = MissionConfig(drone_id=1)


def test_waits_for_plan_vehicle_and_battery_then_takes_off() -> None:
    runner = Runner(CONFIG)
    on_ground = own(3.0, 4.0, 0.0)
    out = runner.tick(own=on_ground, vehicle=ON_GROUND, patrol=None)
    assert (runner.phase, out.objective) == (Phase.WAIT, None)  # no plan
    runner.tick(own=on_ground, vehicle=VehicleStatus(link_ok=True, ready=False))
    assert runner.phase is Phase.WAIT  # vehicle not ready
    runner.tick(own=None, vehicle=ON_GROUND)
    assert runner.phase is Phase.WAIT  # no position yet
    runner.tick(own=on_ground, vehicle=ON_GROUND, battery_frac=0.2)
    assert runner.phase is Phase.WAIT  # battery too low to start
    assert runner.requests() == []

    out = runner.tick(own=on_ground, vehicle=ON_GROUND)
    assert runner.phase is Phase.TAKEOFF
    assert runner.requests() == []  # the vehicle is taken by companion.ownership
    assert runner.state.home == (3.0, 4.0, 0.0)
    # climb straight up from home to the patrol altitude
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO
    ref = out.objective.reference
    assert ref is not None and (ref.x_m, ref.y_m, ref.z_m) == (3.0, 4.0, ALT_M)


def test_wait_for_start_command_honours_its_start_time() -> None:
    runner = Runner(MissionConfig(drone_id=1, wait_for_start=True))
    ground = {"own": own(0.0, 0.0, 0.0), "vehicle": ON_GROUND}
    runner.tick(**ground, wall_unix_s=1000.0)
    assert runner.phase is Phase.WAIT
    start = MissionStart(sender=0, t_s=0.0, start_unix_s=1010.0)
    runner.tick(**ground, wall_unix_s=1001.0, commands=(start,))
    assert runner.phase is Phase.WAIT and runner.state.start_at_unix_s == 1010.0
    runner.tick(**ground, wall_unix_s=1009.9)
    assert runner.phase is Phase.WAIT
    runner.tick(**ground, wall_unix_s=1010.0)
    assert runner.phase is Phase.TAKEOFF


def test_takeoff_reaches_altitude_then_patrols_or_times_out() -> None:
    runner = Runner(CONFIG)
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    runner.tick(own=own(0.0, 0.0, 10.0))
    assert runner.phase is Phase.TAKEOFF
    runner.tick(own=own(0.0, 0.0, ALT_M - 0.5))  # within takeoff_tolerance_m
    assert runner.phase is Phase.PATROL

    stuck = Runner(MissionConfig(drone_id=1, takeoff_timeout_s=5.0))
    stuck.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    for _ in range(60):
        stuck.tick(dt_s=0.1, own=own(0.0, 0.0, 1.0))
    assert stuck.phase is Phase.LAND and "land" in stuck.requests()


def test_patrol_tracks_w_of_mission_time() -> None:
    runner = patrolling(CONFIG, at_tau_s=3.0)
    tau_s = runner.outputs[-1].patrol_time_s
    assert tau_s is not None and tau_s >= 3.0 - 1e-9
    out = runner.tick(own=own(15.0, 0.0, ALT_M))
    assert out.objective is not None and out.objective.mode is ControlMode.TRACK
    assert out.patrol_time_s == pytest.approx(tau_s + 0.1)
    (x, y, z, yaw), (vx, _, _, _) = PATROL.sample(tau_s + 0.1)
    ref = out.objective.reference
    assert ref is not None
    assert (ref.x_m, ref.y_m, ref.z_m, ref.yaw_rad, ref.vx_m_s) == pytest.approx((x, y, z, yaw, vx))
    assert out.camera_target is None  # camera along the direction of travel


def test_patrol_starts_by_flying_to_w_at_its_start() -> None:
    runner = Runner(CONFIG)
    runner.tick(own=own(-30.0, 0.0, 0.0), vehicle=ON_GROUND)
    out = runner.tick(own=own(-30.0, 0.0, ALT_M))
    assert runner.phase is Phase.PATROL
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO
    assert out.patrol_time_s == 0.0
    for _ in range(50):  # the patrol clock stays at 0 until the drone reaches w(0)
        out = runner.tick(own=own(-10.0, 0.0, ALT_M))
    assert out.patrol_time_s == 0.0
    out = runner.tick(own=own(-1.0, 0.0, ALT_M))
    assert out.objective is not None and out.objective.mode is ControlMode.TRACK
    assert out.patrol_time_s == 0.0  # tau starts now
    out = runner.tick(dt_s=1.0, own=own(0.0, 0.0, ALT_M))
    assert out.patrol_time_s == pytest.approx(eased_s(1.0))  # its rate eased in


def test_patrol_finished_return_land_landed() -> None:
    runner = patrolling(CONFIG, at_tau_s=40.5)
    out = runner.tick(dt_s=1.0, own=own(10.0, 0.0, ALT_M))
    assert runner.phase is Phase.RETURN
    assert runner.state.reason == "patrol finished"
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO
    ref = out.objective.reference
    assert ref is not None and (ref.x_m, ref.y_m, ref.z_m) == (0.0, 0.0, ALT_M)
    out = runner.tick(own=own(0.5, 0.0, ALT_M))  # home
    assert runner.phase is Phase.LAND and out.objective is None
    assert runner.requests()[-1] == "land"
    runner.tick(own=own(0.0, 0.0, 5.0))
    assert runner.phase is Phase.LAND  # still descending
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    assert runner.phase is Phase.LANDED
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    assert runner.phase is Phase.LANDED and runner.outputs[-1].objective is None


def test_step_is_pure() -> None:
    state = MissionState()
    inputs = MissionInputs(
        t_s=1.0, own=own(0.0, 0.0, 0.0), battery_frac=0.9, vehicle=ON_GROUND, patrol=PATROL
    )
    first = step(state, inputs, CONFIG)
    second = step(state, inputs, CONFIG)
    assert first == second
    assert state == MissionState()  # the input state is untouched


def test_operator_commands_before_takeoff_cancel_the_mission() -> None:
    runner = Runner(CONFIG)
    cancel = MissionCommand(sender=0, t_s=0.0, kind=CommandKind.ABORT)
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=VehicleStatus(ready=False), commands=(cancel,))
    assert runner.phase is Phase.LANDED
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    assert runner.phase is Phase.LANDED  # it does not take off afterwards


def test_patrol_time_is_not_counted_while_away() -> None:
    """The patrol's mission time is paused outside PATROL and re-based on return (here by a
    link loss, which pauses it like an inspection does)."""
    runner = patrolling(CONFIG, at_tau_s=10.0)
    tau_before = runner.outputs[-1].patrol_time_s
    assert tau_before is not None
    runner.tick(vehicle=VehicleStatus(link_ok=False, airborne=True), own=own(50.0, 0.0, ALT_M))
    for _ in range(20):
        runner.tick(
            dt_s=0.5, vehicle=VehicleStatus(link_ok=False, airborne=True), own=own(50.0, 0.0, ALT_M)
        )
    (x, y, z, _), _ = PATROL.sample(runner.state.patrol_clock.tau_paused_s)  # type: ignore[union-attr]
    out = runner.tick(own=own(x, y, z), vehicle=AIRBORNE)
    assert runner.phase is Phase.PATROL
    assert out.patrol_time_s == pytest.approx(tau_before, abs=0.11)
    out = runner.tick(dt_s=2.0, own=own(x + 1.0, y, z))
    assert out.patrol_time_s == pytest.approx(tau_before + eased_s(2.0), abs=0.11)
    assert math.isfinite(out.patrol_time_s or math.nan)
