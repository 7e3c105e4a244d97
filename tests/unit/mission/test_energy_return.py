"""Return on energy, the wait for a battery swap, and the resume where the patrol broke off."""

from __future__ import annotations

import pytest

from companion.control.types import ControlMode
from companion.mission import MissionConfig, VehicleStatus, restored
from swarmcore.wire import CommandKind, MissionCommand, Phase
from tests.unit.mission.helpers import ALT_M, ON_GROUND, PATROL, Runner, own, patrolling

DRAIN = 28.0 / 3.6 / 3300.0  # ArduCopter SITL's default copter: 28 A from 3300 mAh, per second
CONFIG = MissionConfig(drone_id=1)
RESUME = MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RESUME, reason="battery swapped")


def need_at(x_m: float) -> float:
    """What the way home from (x, 0, ALT) to the origin needs, as the defaults compute it."""
    return 0.2 + DRAIN * (x_m / 5.0 + (ALT_M - 10.0) / 1.5 + 10.0 / 0.5) * 1.25


def energy_return(config: MissionConfig = CONFIG) -> tuple[Runner, float]:
    """Patrolling at tau 10 s (x = 50 m), the battery dropping: returns; the tau it left."""
    runner = patrolling(config, at_tau_s=10.0)
    tau_s = runner.outputs[-1].patrol_time_s
    assert tau_s is not None
    (x, y, z, _), _ = PATROL.sample(tau_s)
    runner.tick(own=own(x, y, z), battery_frac=need_at(x) + 0.02, drain_frac_per_s=DRAIN)
    assert runner.phase is Phase.PATROL
    runner.tick(dt_s=0.0001, own=own(x, y, z), battery_frac=need_at(x) - 0.005,
                drain_frac_per_s=DRAIN)
    assert runner.phase is Phase.RETURN
    return runner, runner.state.patrol_clock.tau_paused_s  # type: ignore[union-attr]


def land_home(runner: Runner, battery: float = 0.25) -> None:
    runner.tick(own=own(0.5, 0.0, ALT_M), battery_frac=battery, drain_frac_per_s=DRAIN)
    assert runner.phase is Phase.LAND and runner.requests()[-1] == "land"
    runner.tick(own=own(0.5, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=battery)


def test_returns_when_what_is_left_no_longer_covers_the_way_home_and_the_reserve() -> None:
    runner, _ = energy_return()
    reason = runner.state.reason
    assert reason.startswith("low energy: ")
    assert "needed to get home with the 20 % reserve" in reason
    out = runner.outputs[-1]
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO


def test_the_need_grows_with_the_distance_home() -> None:
    near, far = patrolling(CONFIG, at_tau_s=2.0), patrolling(CONFIG, at_tau_s=18.0)
    battery = (need_at(10.0) + need_at(90.0)) / 2.0
    near.tick(own=own(10.0, 0.0, ALT_M), battery_frac=battery, drain_frac_per_s=DRAIN)
    far.tick(own=own(90.0, 0.0, ALT_M), battery_frac=battery, drain_frac_per_s=DRAIN)
    assert near.phase is Phase.PATROL and far.phase is Phase.RETURN


def test_without_a_measured_drain_the_fixed_level_is_the_fallback() -> None:
    runner = patrolling(CONFIG)
    runner.tick(own=own(25.0, 0.0, ALT_M), battery_frac=0.26)
    assert runner.phase is Phase.PATROL
    runner.tick(own=own(25.0, 0.0, ALT_M), battery_frac=0.25)
    assert runner.phase is Phase.RETURN and "no measured drain" in runner.state.reason


def test_an_energy_return_lands_and_waits_for_the_swap_instead_of_ending() -> None:
    runner, tau_s = energy_return()
    land_home(runner)
    assert runner.phase is Phase.AWAIT_SWAP
    for _ in range(50):  # a fresh battery alone does not start the motors
        out = runner.tick(own=own(0.5, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=1.0)
        assert out.phase is Phase.AWAIT_SWAP and out.objective is None
        assert out.patrol_time_s == pytest.approx(tau_s)
    assert runner.requests() == ["land"]


def test_resume_needs_the_fresh_battery_then_rejoins_the_patrol_where_it_stopped() -> None:
    runner, tau_s = energy_return()
    land_home(runner)
    runner.tick(own=own(0.5, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=0.5, commands=(RESUME,))
    assert runner.phase is Phase.AWAIT_SWAP
    assert runner.events("resume") == ["resume refused: battery 50 %, resume needs 90 %"]
    out = runner.tick(own=own(0.5, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=1.0,
                      commands=(RESUME,))
    assert runner.phase is Phase.TAKEOFF and f"tau = {tau_s:.1f} s" in runner.state.reason
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO
    runner.tick(own=own(0.5, 0.0, ALT_M), battery_frac=1.0)
    out = runner.outputs[-1]
    assert runner.phase is Phase.PATROL and out.objective is not None
    (x, y, z, _), _ = PATROL.sample(tau_s)
    assert out.objective.mode is ControlMode.GOTO  # back to w(tau), not to w(0)
    assert out.objective.reference is not None
    assert (out.objective.reference.x_m, out.objective.reference.y_m) == pytest.approx((x, y))
    out = runner.tick(own=own(x, y, z), battery_frac=1.0)
    assert out.objective is not None and out.objective.mode is ControlMode.TRACK
    assert out.patrol_time_s == pytest.approx(tau_s)
    assert runner.state.swap_after_landing is False


def test_resume_refused_while_the_vehicle_is_not_ready() -> None:
    runner, _ = energy_return()
    land_home(runner)
    not_ready = VehicleStatus(link_ok=True, ready=False, airborne=False)
    runner.tick(own=own(0.5, 0.0, 0.0), vehicle=not_ready, battery_frac=1.0, commands=(RESUME,))
    assert runner.phase is Phase.AWAIT_SWAP and runner.events("resume")


def test_a_link_loss_on_the_ground_does_not_leave_the_wait() -> None:
    runner, _ = energy_return()
    land_home(runner)
    runner.tick(own=None, vehicle=VehicleStatus(link_ok=False), battery_frac=None)
    assert runner.phase is Phase.AWAIT_SWAP


@pytest.mark.parametrize("kind", [CommandKind.ABORT, CommandKind.RETURN])
def test_the_operator_ends_the_wait_with_abort_or_return(kind: CommandKind) -> None:
    runner, _ = energy_return()
    land_home(runner)
    runner.tick(own=own(0.5, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=1.0,
                commands=(MissionCommand(sender=0, t_s=0.0, kind=kind),))
    assert runner.phase is Phase.LANDED


def test_critical_battery_lands_where_it_is_and_waits_for_the_swap() -> None:
    runner = patrolling(CONFIG)
    runner.tick(own=own(25.0, 0.0, ALT_M), battery_frac=0.1)
    assert runner.phase is Phase.LAND and "critical battery" in runner.state.reason
    runner.tick(own=own(25.0, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=0.1)
    assert runner.phase is Phase.AWAIT_SWAP


def test_an_operator_return_or_the_patrol_s_end_still_ends_with_landed() -> None:
    runner = patrolling(CONFIG)
    runner.tick(own=own(25.0, 0.0, ALT_M),
                commands=(MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RETURN),))
    land_home(runner, battery=0.8)
    assert runner.phase is Phase.LANDED
    done = patrolling(CONFIG, at_tau_s=PATROL.end_time_s + 0.2)  # ends at home: lands
    assert done.phase is Phase.LAND and done.state.patrol_done
    done.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=0.1)
    assert done.phase is Phase.LANDED


def test_a_restarted_companion_waits_then_resumes_from_the_tau_on_disk() -> None:
    runner = Runner(CONFIG, state=restored(23.5, "restarted"))
    out = runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=1.0)
    assert out.phase is Phase.AWAIT_SWAP and out.patrol_time_s == 23.5
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=1.0, commands=(RESUME,))
    assert runner.phase is Phase.TAKEOFF
    out = runner.tick(own=own(0.0, 0.0, ALT_M), battery_frac=1.0)
    (x, y, _, _), _ = PATROL.sample(23.5)
    assert out.objective is not None and out.objective.reference is not None
    assert (out.objective.reference.x_m, out.objective.reference.y_m) == pytest.approx((x, y))


def test_without_await_swap_an_energy_landing_ends_the_mission() -> None:
    runner, _ = energy_return(MissionConfig(drone_id=1, await_swap=False))
    land_home(runner)
    assert runner.phase is Phase.LANDED


def test_an_energy_return_after_the_coverage_part_needs_no_swap() -> None:
    runner, tau_s = energy_return(MissionConfig(drone_id=1, coverage_end_s=8.0))
    assert tau_s > 8.0  # only the transit home was left
    assert runner.state.patrol_done  # finished on disk and on the bus: nothing to resume
    land_home(runner)
    assert runner.phase is Phase.LANDED


def test_an_energy_return_before_the_coverage_end_leaves_the_patrol_unfinished() -> None:
    runner, tau_s = energy_return(MissionConfig(drone_id=1, coverage_end_s=30.0))
    assert tau_s < 30.0 and not runner.state.patrol_done
    land_home(runner)
    assert runner.phase is Phase.AWAIT_SWAP


def test_a_planned_sortie_ends_at_its_break_and_the_next_flies_on_from_there() -> None:
    """`groundstation plan --fit-battery sorties`: home at the planned break, whatever the
    battery says; after the swap and RESUME the patrol goes on from the break, once."""
    runner = patrolling(MissionConfig(drone_id=1, sortie_ends_s=(12.0,)), at_tau_s=11.5)
    assert runner.phase is Phase.PATROL
    for _ in range(20):
        clock = runner.state.patrol_clock
        assert clock is not None
        (x, y, z, _), _ = PATROL.sample(clock.tau_s(runner.t_s + 0.1))
        runner.tick(own=own(x, y, z), battery_frac=0.9)
        if runner.phase is not Phase.PATROL:
            break
    assert runner.phase is Phase.RETURN
    assert runner.state.reason == "planned sortie ends at tau = 12.0 s"
    tau_s = runner.state.patrol_clock.tau_paused_s  # type: ignore[union-attr]
    assert 12.0 <= tau_s < 12.2
    land_home(runner, battery=0.6)
    assert runner.phase is Phase.AWAIT_SWAP
    runner.tick(own=own(0.5, 0.0, 0.0), vehicle=ON_GROUND, battery_frac=1.0, commands=(RESUME,))
    runner.tick(own=own(0.5, 0.0, ALT_M), battery_frac=1.0)
    (x, y, z, _), _ = PATROL.sample(tau_s)
    for _ in range(60):  # rejoined at the break, the clock runs past it: no second return
        clock = runner.state.patrol_clock
        assert clock is not None
        if clock.running:
            (x, y, z, _), _ = PATROL.sample(clock.tau_s(runner.t_s + 0.1))
        runner.tick(own=own(x, y, z), battery_frac=1.0)
        assert runner.phase is Phase.PATROL
    assert runner.state.patrol_clock.tau_s(runner.t_s) > tau_s + 0.5  # type: ignore[union-attr]
