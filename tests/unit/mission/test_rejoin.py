"""The rejoin of the patrol after a pause: back to w(tau paused), settled there, then tau runs
again with its rate eased in (`PatrolClock`), so the reference leaves the drone from rest.

Closed loop against the stub's calibrated responses (ArduCopter's jerk-limited shaping, PX4's
velocity PID against drag; about 1 s to reach a commanded speed): switching to TRACK on the
way in, against the lane's direction, at the lane's speed, overshot the reference by metres."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import pytest

from companion.control import Controller, ControllerParams, OwnState, Snapshot
from companion.control.types import ControlMode
from companion.mission import MissionConfig, MissionInputs, MissionState, PatrolClock, step
from companion.motion import VelocityEnvelope
from sim_vehicle_stub.kinematics import (
    Kinematics,
    MotionCommand,
    PidResponse,
    Response,
    ShapedResponse,
    VehicleState,
)
from swarmcore.plan import Trajectory
from swarmcore.wire import Phase

from .helpers import AIRBORNE, ALT_M, PATROL, RAMP_S, Runner, eased_s, own, patrolling

CONFIG = MissionConfig(drone_id=1)
DT_S = 0.05
# 200 m east: up to 5 m/s in 5 s, the lane, down to rest at its end in 5 s
LANE = Trajectory(
    knots=[
        (0.0, 0.0, 0.0, ALT_M, 0.0, 0.0),
        (5.0, 12.5, 0.0, ALT_M, 0.0, 5.0),
        (40.0, 187.5, 0.0, ALT_M, 0.0, 5.0),
        (45.0, 200.0, 0.0, ALT_M, 0.0, 0.0),
    ]
)
TAU_PAUSED_S = 20.0  # w = (87.5, 0) mid-lane, at 5 m/s east


def test_the_clock_runs_again_only_once_the_drone_has_settled_at_w_tau() -> None:
    runner = patrolling(CONFIG, at_tau_s=6.0)
    tau_paused = runner.state.patrol_clock.tau_s(runner.t_s)  # type: ignore[union-attr]
    runner.state = replace(runner.state, patrol_clock=PatrolClock(tau_paused))  # paused
    (x, y, z, _), (vx, _, _, _) = PATROL.sample(tau_paused)
    # there, but still flying at 3 m/s (against the lane): GOTO on, the clock paused
    arriving = OwnState(x + 0.5, y, z, 0.0, -3.0, 0.0, 0.0)
    out = runner.tick(own=arriving)
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO
    assert out.patrol_time_s == pytest.approx(tau_paused)
    # settled (under rejoin_speed_m_s): TRACK from tau paused, the reference at rest
    out = runner.tick(own=OwnState(x + 0.5, y, z, 0.0, -0.5, 0.0, 0.0))
    assert out.objective is not None and out.objective.mode is ControlMode.TRACK
    assert out.patrol_time_s == pytest.approx(tau_paused)
    assert out.objective.reference is not None and out.objective.reference.vx_m_s == 0.0
    # half-way through the ramp: half the lane's speed; after it, the lane's speed
    out = runner.tick(dt_s=0.5 * RAMP_S, own=own(x, y, z))
    assert out.patrol_time_s == pytest.approx(tau_paused + eased_s(0.5 * RAMP_S))
    assert out.objective is not None and out.objective.reference is not None
    assert out.objective.reference.vx_m_s == pytest.approx(0.5 * vx)
    out = runner.tick(dt_s=RAMP_S, own=own(x, y, z))
    assert out.patrol_time_s == pytest.approx(tau_paused + eased_s(1.5 * RAMP_S))
    assert out.objective is not None and out.objective.reference is not None
    assert out.objective.reference.vx_m_s == pytest.approx(vx)


def test_the_eased_clock_covers_the_same_path_and_pauses_where_it_is() -> None:
    clock = PatrolClock(10.0).run_from(100.0, ramp_s=4.0)
    assert clock.tau_s(100.0) == 10.0 and clock.rate(100.0) == 0.0
    assert clock.tau_s(102.0) == pytest.approx(10.5) and clock.rate(102.0) == pytest.approx(0.5)
    assert clock.tau_s(104.0) == pytest.approx(12.0) and clock.rate(104.0) == 1.0
    assert clock.tau_s(110.0) == pytest.approx(18.0)  # then at the plan's pace, 2 s behind
    taus = [clock.tau_s(100.0 + 0.01 * i) for i in range(1000)]
    assert all(b >= a for a, b in itertools.pairwise(taus))  # never backwards
    paused = clock.pause(103.0)
    assert not paused.running and paused.tau_paused_s == pytest.approx(10.0 + 9.0 / 8.0)
    assert PatrolClock(5.0).run_from(1.0).tau_s(3.0) == 7.0  # no ramp: the plain re-base


@dataclass
class _Flight:
    max_error_m: float  # truth vs w(tau) over the TRACK ticks after the rejoin
    rejoined_s: float  # when TRACK began, from the start of the flight


def _fly_the_rejoin(response: Response, config: MissionConfig,
                    start_xy: tuple[float, float]) -> _Flight:
    """From rest at `start_xy`, the patrol paused at TAU_PAUSED_S: the mission, the controller
    and the stub's response, 30 s; the largest error once TRACK is on."""
    kin = Kinematics(
        state=VehicleState(north_m=start_xy[1], east_m=start_xy[0], down_m=-ALT_M,
                           on_ground=False),
        response=response,
    )
    controller = Controller(ControllerParams())
    state = MissionState(phase=Phase.PATROL, home=(0.0, 0.0, 0.0),
                         patrol_clock=PatrolClock(TAU_PAUSED_S))
    max_error_m, rejoined_s = 0.0, math.nan
    for i in range(int(30.0 / DT_S)):
        t_s = i * DT_S
        s = kin.state
        me = OwnState(s.east_m, s.north_m, -s.down_m, 0.0, s.ve_m_s, s.vn_m_s, -s.vd_m_s)
        state, out = step(state, MissionInputs(t_s=t_s, own=me, battery_frac=0.9,
                                               vehicle=AIRBORNE, patrol=LANE), config)
        assert out.objective is not None
        if out.objective.mode is ControlMode.TRACK:
            assert out.patrol_time_s is not None
            if math.isnan(rejoined_s):
                rejoined_s = t_s
            (x, y, _, _), _ = LANE.sample(out.patrol_time_s)
            max_error_m = max(max_error_m, math.hypot(me.x_m - x, me.y_m - y))
        u = controller.step(Snapshot(t_s, 1, me, out.objective, (), None,
                                     VelocityEnvelope())).command
        kin.step(MotionCommand(velocity_ned_m_s=(u.vy_m_s, u.vx_m_s, -u.vz_m_s), offboard=True),
                 DT_S, True)
    assert not math.isnan(rejoined_s)
    return _Flight(max_error_m, rejoined_s)


# the old rule: TRACK at the lane's speed as soon as within the tolerance, moving or not
SWITCH_ON_THE_WAY_IN = replace(CONFIG, rejoin_speed_m_s=100.0, rejoin_ramp_s=0.0)


@pytest.mark.parametrize(
    ("response", "old_at_least_m"),
    [(ShapedResponse(), 10.0), (PidResponse(), 4.0)],
    ids=["ardupilot", "px4"],
)
@pytest.mark.parametrize("start_xy", [(130.0, 0.0), (100.0, -10.0), (87.5, 30.0)],
                         ids=["ahead-on-the-lane", "ahead-beside", "abeam"])
def test_the_rejoin_does_not_overshoot_against_a_lagging_vehicle(
    response: Response, old_at_least_m: float, start_xy: tuple[float, float]
) -> None:
    new = _fly_the_rejoin(response, CONFIG, start_xy)
    assert new.max_error_m < 2.5
    if start_xy == (130.0, 0.0):  # the worst case of the old rule (against the lane)
        old = _fly_the_rejoin(response, SWITCH_ON_THE_WAY_IN, start_xy)
        assert old.max_error_m > old_at_least_m
        assert new.rejoined_s - old.rejoined_s < 2.0  # settling costs little time


def test_the_rejoin_also_starts_the_patrol_after_the_take_off() -> None:
    runner = Runner(CONFIG)
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=AIRBORNE)
    assert runner.phase is Phase.TAKEOFF
    out = runner.tick(own=OwnState(0.0, 0.0, ALT_M, 0.0, 0.0, 0.0, 2.0))  # still climbing
    assert runner.phase is Phase.PATROL and out.objective is not None
    assert out.objective.mode is ControlMode.TRACK  # vertical speed does not hold it back
