"""Failsafes at any point of the mission: vehicle link lost, low and critical battery, keep-in
breach, operator abort and return, a teammate lost, the vehicle landing on its own."""

from __future__ import annotations

import math

import pytest

from companion.control.fence import PolygonArea
from companion.control.types import ControlMode
from companion.mission import MissionConfig, TeammateLostPolicy, VehicleStatus
from swarmcore.wire import AlertKind, CommandKind, MissionCommand, Phase, make_target_id
from tests.support.states import drone_state

from .helpers import ALT_M, ON_GROUND, Runner, alert, own, patrolling, seen

CONFIG = MissionConfig(drone_id=1)
LINK_DOWN = VehicleStatus(link_ok=False, ready=False, airborne=True)
TARGET = (30.0, 8.0)


def _in_phase(phase: Phase, config: MissionConfig = CONFIG) -> Runner:
    """A runner brought (through real transitions) into `phase`."""
    if phase is Phase.TAKEOFF:
        runner = Runner(config)
        runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
        runner.tick(own=own(0.0, 0.0, 5.0))
    else:
        runner = patrolling(config)
    if phase is Phase.INSPECT:
        for _ in range(config.confirmation_frames):
            runner.tick(detections=(seen(*TARGET),))
    elif phase is Phase.IDENTIFY:
        tid = make_target_id(3, 1)
        runner.tick(
            alerts=(alert(AlertKind.CONFIRMED, tid, *TARGET, sender=3, ring_radius_m=12.0),)
        )
    elif phase is Phase.RETURN:
        runner.tick(
            own=own(50.0, 0.0, ALT_M),
            commands=(MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RETURN),),
        )
    elif phase is Phase.LAND:
        runner.tick(commands=(MissionCommand(sender=0, t_s=0.0, kind=CommandKind.ABORT),))
    assert runner.phase is phase
    return runner


FLYING = [Phase.TAKEOFF, Phase.PATROL, Phase.INSPECT, Phase.IDENTIFY, Phase.RETURN, Phase.LAND]
WORKING = [Phase.PATROL, Phase.INSPECT, Phase.IDENTIFY]


@pytest.mark.parametrize("phase", FLYING)
def test_vehicle_link_lost_in_any_phase_and_back_soon_resumes_it(phase: Phase) -> None:
    runner = _in_phase(phase)
    position = own(0.0, 0.0, 5.0) if phase is Phase.TAKEOFF else own(40.0, 0.0, ALT_M)
    out = runner.tick(own=position, vehicle=LINK_DOWN)
    assert runner.phase is Phase.LINK_LOST and out.objective is None
    for _ in range(50):
        runner.tick(own=position, vehicle=LINK_DOWN)
    n_requests = len(runner.requests())
    out = runner.tick(own=position)
    assert runner.phase is phase
    # Nothing asked of the vehicle: taking it back is the ownership policy's call (it reads the
    # mode first); the mission only says it has something to fly.
    assert runner.requests()[n_requests:] == []
    assert phase is Phase.LAND or out.objective is not None


@pytest.mark.parametrize("phase", WORKING)
def test_vehicle_link_back_too_late_means_return(phase: Phase) -> None:
    runner = _in_phase(phase)
    runner.tick(vehicle=LINK_DOWN, own=own(40.0, 0.0, ALT_M))
    runner.tick(dt_s=CONFIG.link_resume_s + 1.0, vehicle=LINK_DOWN, own=own(40.0, 0.0, ALT_M))
    assert runner.phase is Phase.LINK_LOST
    out = runner.tick(own=own(40.0, 0.0, ALT_M))
    assert runner.phase is Phase.RETURN
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO


def test_vehicle_link_back_on_the_ground_means_landed() -> None:
    runner = _in_phase(Phase.PATROL)
    runner.tick(vehicle=LINK_DOWN)
    runner.tick(dt_s=5.0, own=own(10.0, 0.0, 0.0), vehicle=ON_GROUND)  # its failsafe landed it
    assert runner.phase is Phase.LANDED


@pytest.mark.parametrize("phase", [Phase.TAKEOFF, *WORKING, Phase.RETURN])
def test_operator_abort_lands_where_it_is(phase: Phase) -> None:
    runner = _in_phase(phase)
    n = len(runner.requests())
    out = runner.tick(commands=(MissionCommand(sender=0, t_s=0.0, kind=CommandKind.ABORT),))
    assert runner.phase is Phase.LAND and out.objective is None
    assert runner.requests()[n:] == ["land"]


@pytest.mark.parametrize("phase", [Phase.TAKEOFF, *WORKING])
def test_operator_return_flies_home(phase: Phase) -> None:
    runner = _in_phase(phase)
    out = runner.tick(
        own=own(40.0, 0.0, ALT_M),
        commands=(MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RETURN, reason="weather"),),
    )
    assert runner.phase is Phase.RETURN and runner.state.reason == "operator return"
    assert out.objective is not None and out.objective.mode is ControlMode.GOTO
    assert runner.state.inspection is None and runner.state.identification is None


@pytest.mark.parametrize("phase", [Phase.TAKEOFF, *WORKING])
def test_low_battery_returns_critical_battery_lands(phase: Phase) -> None:
    runner = _in_phase(phase)
    runner.tick(own=own(40.0, 0.0, ALT_M), battery_frac=0.24)
    assert runner.phase is Phase.RETURN and "low battery" in runner.state.reason
    runner.tick(own=own(40.0, 0.0, ALT_M), battery_frac=0.11)
    assert runner.phase is Phase.LAND and "critical battery" in runner.state.reason
    assert runner.requests()[-1] == "land"


@pytest.mark.parametrize("phase", WORKING)
def test_keep_in_breach_returns(phase: Phase) -> None:
    fence = PolygonArea(((-10.0, -30.0), (120.0, -30.0), (120.0, 30.0), (-10.0, 30.0)))
    config = MissionConfig(drone_id=1, keep_in=fence, keep_in_margin_m=1.0)
    runner = _in_phase(phase, config)
    runner.tick(own=own(40.0, 30.5, ALT_M))  # outside, but within the margin
    assert runner.phase is phase
    runner.tick(own=own(40.0, 32.0, ALT_M))
    assert runner.phase is Phase.RETURN and "keep-in breach" in runner.state.reason


def test_vehicle_landing_on_its_own_ends_the_mission() -> None:
    runner = _in_phase(Phase.PATROL)
    runner.tick(own=own(20.0, 0.0, 0.0), vehicle=ON_GROUND)
    assert runner.phase is Phase.LANDED


def test_teammate_lost_is_noted_and_the_mission_goes_on_by_default() -> None:
    runner = _in_phase(Phase.PATROL)
    runner.tick(lost_teammates=(2,))
    assert runner.phase is Phase.PATROL
    assert runner.events("teammate_lost") == ["drone 2"]


@pytest.mark.parametrize("phase", WORKING)
def test_teammate_lost_with_return_policy_returns(phase: Phase) -> None:
    runner = _in_phase(phase, MissionConfig(drone_id=1, on_teammate_lost=TeammateLostPolicy.RETURN))
    runner.tick(lost_teammates=(3,), own=own(40.0, 0.0, ALT_M))
    assert runner.phase is Phase.RETURN and "teammate lost" in runner.state.reason


def _ring_xy(radius_m: float, bearing_deg: float) -> tuple[float, float]:
    b = math.radians(bearing_deg)
    return TARGET[0] + radius_m * math.cos(b), TARGET[1] + radius_m * math.sin(b)


def test_teammate_lost_on_the_ring_the_others_re_form_and_identify() -> None:
    """Owner 1 and recruits 2, 3 are on the ring; 1 vanishes. Drone 2's ring loses it, the two
    that remain space themselves at 180 deg, and 2 (now the lowest id) reports identified."""
    tid = make_target_id(1, 7)
    runner = patrolling(MissionConfig(drone_id=2))
    runner.tick(alerts=(alert(AlertKind.CONFIRMED, tid, *TARGET, sender=1, ring_radius_m=12.0),))
    assert runner.phase is Phase.IDENTIFY
    p1, p2, p3 = (_ring_xy(12.0, b) for b in (0.0, 120.0, 240.0))
    three = {1: drone_state(1, *p1, phase=Phase.IDENTIFY, target=tid),
             3: drone_state(3, *p3, phase=Phase.IDENTIFY, target=tid)}
    for _ in range(50):
        out = runner.tick(own=own(*p2, ALT_M), peers=three)
    assert out.objective.ring.member_ids == frozenset({1, 3})  # type: ignore[union-attr]
    assert not runner.alerts(AlertKind.IDENTIFIED)  # 1 has the lowest id: 1 reports
    # drone 1 vanishes (liveliness): it is no longer among the fresh peers
    out = runner.tick(own=own(*p2, ALT_M), peers={3: three[3]}, lost_teammates=(1,))
    assert out.objective.ring.member_ids == frozenset({3})  # type: ignore[union-attr]
    assert runner.phase is Phase.IDENTIFY
    q2, q3 = _ring_xy(12.0, 90.0), _ring_xy(12.0, 270.0)  # the controller re-spaces them
    for _ in range(int(10.0 / 0.1) + 5):
        runner.tick(own=own(*q2, ALT_M),
                    peers={3: drone_state(3, *q3, phase=Phase.IDENTIFY, target=tid)})
    (identified,) = runner.alerts(AlertKind.IDENTIFIED)
    assert identified.target_id == tid and identified.sender == 2
    assert runner.phase is Phase.PATROL


def test_failsafes_are_ignored_once_landed() -> None:
    runner = _in_phase(Phase.LAND)
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    assert runner.phase is Phase.LANDED
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=VehicleStatus(link_ok=False), battery_frac=0.01)
    assert runner.phase is Phase.LANDED


@pytest.mark.parametrize(
    ("kind", "expected"), [(CommandKind.ABORT, Phase.LAND), (CommandKind.RETURN, Phase.RETURN)]
)
def test_operator_command_while_link_lost_is_carried_out_when_it_is_back(
    kind: CommandKind, expected: Phase
) -> None:
    runner = _in_phase(Phase.PATROL)
    runner.tick(vehicle=LINK_DOWN, own=own(40.0, 0.0, ALT_M))
    runner.tick(
        vehicle=LINK_DOWN,
        own=own(40.0, 0.0, ALT_M),
        commands=(MissionCommand(sender=0, t_s=0.0, kind=kind),),
    )
    assert runner.phase is Phase.LINK_LOST
    runner.tick(own=own(40.0, 0.0, ALT_M))
    assert runner.phase is expected


def test_a_lost_teammates_open_suspicion_can_be_inspected_by_others() -> None:
    runner = _in_phase(Phase.PATROL)
    tid = make_target_id(2, 1)
    runner.tick(alerts=(alert(AlertKind.SUSPECTED, tid, *TARGET, sender=2),))
    for _ in range(10):  # drone 2 is on it: this drone does not start Phase 2 there
        runner.tick(detections=(seen(*TARGET),))
    assert runner.phase is Phase.PATROL
    runner.tick(lost_teammates=(2,))
    for _ in range(CONFIG.confirmation_frames):
        runner.tick(detections=(seen(*TARGET),))
    assert runner.phase is Phase.INSPECT
    assert runner.outputs[-1].target_id == tid  # the same target, under its first id
