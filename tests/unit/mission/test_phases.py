"""Phase 1 -> 2 -> 3 and back: detection over m frames, the orbit, confirmation or dismissal,
the ring, identification, recruitment, several targets."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from companion.control.types import ControlMode
from companion.mission import MissionConfig, MissionOutput, TargetStatus
from companion.perception import Detection
from swarmcore.wire import AlertKind, Phase, make_target_id
from tests.support.states import drone_state

from .helpers import ALT_M, PATROL, Runner, alert, eased_s, own, patrolling, seen

CONFIG = MissionConfig(drone_id=1)
TARGET = (30.0, 8.0)


def _reference_xyz(out: MissionOutput) -> tuple[float, float, float]:
    assert out.objective is not None and out.objective.reference is not None
    ref = out.objective.reference
    return ref.x_m, ref.y_m, ref.z_m


def trigger(runner: Runner, target: tuple[float, float] = TARGET) -> MissionOutput:
    """Frames with the target in view until Phase 2 starts (at most m frames)."""
    x0 = runner.outputs[-1].patrol_time_s or 0.0
    for i in range(runner.config.confirmation_frames):
        out = runner.tick(own=own(5.0 * x0 + i, 0.0, ALT_M), detections=(seen(*target),))
        if runner.phase is Phase.INSPECT:
            return out
    raise AssertionError("no Phase 2 after m frames")


def orbit(
    runner: Runner,
    frame: Callable[[int], tuple[Detection, ...]],
    ticks: int = 200,
    until: Phase | None = None,
) -> MissionOutput:
    """Fly the orbit reference exactly, one frame per 1 s tick, until the phase changes."""
    out = runner.outputs[-1]
    for i in range(ticks):
        out = runner.tick(dt_s=1.0, own=own(*_reference_xyz(out)), detections=frame(i))
        if runner.phase is not Phase.INSPECT and (until is None or runner.phase is until):
            return out
    raise AssertionError(f"still in {runner.phase} after {ticks} ticks")


def test_target_in_view_for_m_successive_frames_starts_phase_2() -> None:
    runner = patrolling(CONFIG, at_tau_s=6.0)
    tau_s = runner.outputs[-1].patrol_time_s
    for _ in range(CONFIG.confirmation_frames - 1):
        runner.tick(detections=(seen(*TARGET),))
    runner.tick(detections=())  # a frame without it: not successive any more
    for _ in range(CONFIG.confirmation_frames - 1):
        runner.tick(detections=(seen(*TARGET),))
        runner.tick()  # ticks without a camera frame do not break the sequence
    assert runner.phase is Phase.PATROL
    out = runner.tick(own=own(31.0, 0.0, ALT_M), detections=(seen(30.4, 7.6),))
    assert runner.phase is Phase.INSPECT
    suspected = runner.alerts(AlertKind.SUSPECTED)
    assert len(suspected) == 1 and suspected[0].target_id == make_target_id(1, 1)
    assert suspected[0].x_m == pytest.approx(30.08) and suspected[0].detector == 1
    # orbit the estimate at 5 deg/s, camera on it; the patrol clock is paused
    assert out.objective is not None and out.objective.mode is ControlMode.ORBIT
    assert out.objective.target is not None
    assert (out.objective.target.x_m, out.objective.target.y_m) == pytest.approx((30.08, 7.92))
    assert out.camera_target == pytest.approx((30.08, 7.92, 0.0))
    ref = out.objective.reference
    assert ref is not None and math.hypot(ref.vx_m_s, ref.vy_m_s) == pytest.approx(
        10.0 * math.radians(5.0)
    )
    assert runner.state.patrol_clock is not None and not runner.state.patrol_clock.running
    assert runner.state.patrol_clock.tau_paused_s >= (tau_s or 0.0)
    assert out.target_id == make_target_id(1, 1)


def test_confirmed_after_a_turn_with_views_then_ring_and_alert() -> None:
    runner = patrolling(CONFIG)
    trigger(runner)
    t_start = runner.t_s
    out = orbit(runner, lambda i: (seen(TARGET[0] + 0.3, TARGET[1]),) if i % 3 else ())
    assert runner.phase is Phase.IDENTIFY
    assert runner.t_s - t_start == pytest.approx(72.0, abs=1.0)  # one turn at 5 deg/s
    (confirmed,) = runner.alerts(AlertKind.CONFIRMED)
    assert confirmed.confidence == pytest.approx(2 / 3, abs=0.05)
    assert confirmed.x_m == pytest.approx(TARGET[0] + 0.3, abs=0.05)
    assert confirmed.ring_radius_m is not None and confirmed.ring_radius_m >= 10.0
    assert out.objective is not None and out.objective.mode is ControlMode.RING
    assert out.objective.ring is not None
    assert out.objective.ring.radius_m == confirmed.ring_radius_m
    assert out.objective.ring.member_ids == frozenset()
    assert out.camera_target is not None


def test_false_positive_is_dismissed_and_the_patrol_resumes_where_it_left() -> None:
    runner = patrolling(CONFIG, at_tau_s=6.0)
    trigger(runner)
    tau_paused = runner.state.patrol_clock.tau_paused_s  # type: ignore[union-attr]
    out = orbit(runner, lambda i: ())  # never seen again
    assert runner.phase is Phase.PATROL
    (dismissed,) = runner.alerts(AlertKind.DISMISSED)
    assert dismissed.confidence < 0.05  # only the frame that triggered Phase 2 matched
    # the orbit (begun where the drone was) ends 1.8 m from w(tau_paused), slow: tau runs on
    # from there (re-based), not from the wall time spent orbiting
    (px, py, pz, _), _ = PATROL.sample(tau_paused)
    assert out.objective is not None and out.objective.mode is ControlMode.TRACK
    assert out.patrol_time_s == pytest.approx(tau_paused)
    assert _reference_xyz(out) == pytest.approx((px, py, pz))
    out = runner.tick(dt_s=1.0, own=own(px, py, pz))
    assert out.patrol_time_s == pytest.approx(tau_paused + eased_s(1.0))
    # the dismissed spot does not start Phase 2 again
    for _ in range(10):
        runner.tick(detections=(seen(*TARGET),))
    assert runner.phase is Phase.PATROL
    assert runner.state.targets[0].status is TargetStatus.DISMISSED


def test_too_few_views_is_a_dismissal() -> None:
    runner = patrolling(MissionConfig(drone_id=1, min_confirm_views=500))
    trigger(runner)
    orbit(runner, lambda i: (seen(*TARGET),))
    assert runner.phase is Phase.PATROL and len(runner.alerts(AlertKind.DISMISSED)) == 1


def _identify_alone(runner: Runner) -> MissionOutput:
    trigger(runner)
    return orbit(runner, lambda i: (seen(*TARGET),))


def _on_ring(centre: tuple[float, float], radius_m: float, bearing_deg: float) -> tuple[float, ...]:
    b = math.radians(bearing_deg)
    return (centre[0] + radius_m * math.cos(b), centre[1] + radius_m * math.sin(b), ALT_M)


def test_identified_when_the_ring_holds_the_target_in_view_for_the_set_time() -> None:
    runner = patrolling(CONFIG)
    out = _identify_alone(runner)
    assert runner.phase is Phase.IDENTIFY
    ring = out.objective.ring  # type: ignore[union-attr]
    assert ring is not None
    # off the ring: the clock does not start
    for _ in range(30):
        runner.tick(own=own(TARGET[0] + ring.radius_m + 5.0, TARGET[1], ALT_M))
    assert runner.phase is Phase.IDENTIFY and not runner.alerts(AlertKind.IDENTIFIED)
    on_ring = own(*_on_ring(TARGET, ring.radius_m, 0.0))
    t_formed = runner.t_s + 0.1
    while runner.phase is Phase.IDENTIFY and runner.t_s < t_formed + 30.0:
        runner.tick(own=on_ring)
    assert runner.t_s - t_formed == pytest.approx(CONFIG.identify_hold_s, abs=0.15)
    (identified,) = runner.alerts(AlertKind.IDENTIFIED)
    assert identified.target_id == make_target_id(1, 1)
    assert runner.phase is Phase.PATROL  # the patrol is still unfinished work
    assert runner.state.targets[0].status is TargetStatus.IDENTIFIED


def test_owner_repeats_confirmed_while_the_ring_forms() -> None:
    runner = patrolling(CONFIG)
    _identify_alone(runner)
    n_before = len(runner.alerts(AlertKind.CONFIRMED))
    for _ in range(110):  # 11 s off the ring
        runner.tick(own=own(0.0, 50.0, ALT_M))
    assert len(runner.alerts(AlertKind.CONFIRMED)) - n_before == 2  # every alert_repeat_s = 5 s


def test_teammates_within_recruit_distance_join_the_ring_others_patrol_on() -> None:
    tid = make_target_id(3, 1)
    confirmed = alert(AlertKind.CONFIRMED, tid, 30.0, 8.0, sender=3, ring_radius_m=12.0)
    near = patrolling(MissionConfig(drone_id=1, recruit_distance_m=100.0))
    out = near.tick(alerts=(confirmed,))
    assert near.phase is Phase.IDENTIFY
    assert out.objective is not None and out.objective.mode is ControlMode.RING
    assert out.objective.ring is not None and out.objective.ring.radius_m == 12.0
    assert out.target_id == tid and out.camera_target == (30.0, 8.0, 0.0)
    assert not near.alerts()  # a recruit does not re-broadcast
    far = patrolling(MissionConfig(drone_id=2, recruit_distance_m=10.0))
    far.tick(alerts=(confirmed,))
    assert far.phase is Phase.PATROL


def test_ring_of_three_identifies_and_everyone_resumes() -> None:
    """Drone 1 owns the target; 2 and 3 come to the ring. The lowest id reports; the others
    resume when its IDENTIFIED alert arrives."""
    tid = make_target_id(1, 1)
    owner = patrolling(CONFIG)
    _identify_alone(owner)
    ring = owner.outputs[-1].objective.ring  # type: ignore[union-attr]
    assert ring is not None
    radius = ring.radius_m
    recruit = patrolling(MissionConfig(drone_id=2))
    confirmed = owner.alerts(AlertKind.CONFIRMED)[0]
    recruit.tick(alerts=(confirmed,))
    assert recruit.phase is Phase.IDENTIFY
    p1, p2, p3 = (_on_ring(TARGET, radius, b) for b in (0.0, 120.0, 240.0))
    mates_of_1 = {
        2: drone_state(2, p2[0], p2[1], phase=Phase.IDENTIFY, target=tid),
        3: drone_state(3, p3[0], p3[1], phase=Phase.IDENTIFY, target=tid),
    }
    mates_of_2 = {
        1: drone_state(1, p1[0], p1[1], phase=Phase.IDENTIFY, target=tid),
        3: drone_state(3, p3[0], p3[1], phase=Phase.IDENTIFY, target=tid),
    }
    out = owner.tick(own=own(*p1), peers=mates_of_1)
    assert out.objective.ring.member_ids == frozenset({2, 3})  # type: ignore[union-attr]
    for _ in range(int(CONFIG.identify_hold_s / 0.1) + 2):
        owner.tick(own=own(*p1), peers=mates_of_1)
        recruit.tick(own=own(*p2), peers=mates_of_2)
    assert owner.phase is Phase.PATROL and len(owner.alerts(AlertKind.IDENTIFIED)) == 1
    assert recruit.phase is Phase.IDENTIFY and not recruit.alerts(AlertKind.IDENTIFIED)
    recruit.tick(own=own(*p2), alerts=tuple(owner.alerts(AlertKind.IDENTIFIED)))
    assert recruit.phase is Phase.PATROL


def test_uneven_ring_is_not_held() -> None:
    tid = make_target_id(1, 1)
    runner = patrolling(CONFIG)
    _identify_alone(runner)
    radius = runner.outputs[-1].objective.ring.radius_m  # type: ignore[union-attr]
    p1, p2 = _on_ring(TARGET, radius, 0.0), _on_ring(TARGET, radius, 60.0)  # gap 60, not 180
    for _ in range(200):
        runner.tick(own=own(*p1),
                    peers={2: drone_state(2, p2[0], p2[1], phase=Phase.IDENTIFY, target=tid)})
    assert runner.phase is Phase.IDENTIFY and not runner.alerts(AlertKind.IDENTIFIED)


def test_ring_not_held_in_time_is_given_up_and_not_rejoined() -> None:
    runner = patrolling(MissionConfig(drone_id=2, identify_timeout_s=20.0))
    tid = make_target_id(3, 1)
    confirmed = alert(AlertKind.CONFIRMED, tid, 30.0, 8.0, sender=3, ring_radius_m=12.0)
    runner.tick(alerts=(confirmed,))
    for _ in range(25):
        runner.tick(dt_s=1.0, own=own(0.0, 60.0, ALT_M))
    assert runner.phase is Phase.PATROL
    runner.tick(alerts=(confirmed,))  # the owner's repeat
    assert runner.phase is Phase.PATROL


def test_two_drones_seeing_one_survivor_make_one_target() -> None:
    """Both start Phase 2 on the same survivor; their alerts cross. Both end up with the
    smaller id, and the one that hears the other's confirmation joins its ring."""
    a, b = patrolling(MissionConfig(drone_id=1)), patrolling(MissionConfig(drone_id=2))
    trigger(a)
    trigger(b, (TARGET[0] + 1.0, TARGET[1] - 1.0))
    (sus_a,), (sus_b,) = a.alerts(AlertKind.SUSPECTED), b.alerts(AlertKind.SUSPECTED)
    assert sus_a.target_id != sus_b.target_id
    a.tick(dt_s=1.0, own=own(*_reference_xyz(a.outputs[-1])), alerts=(sus_b,))
    b.tick(dt_s=1.0, own=own(*_reference_xyz(b.outputs[-1])), alerts=(sus_a,))
    one = min(sus_a.target_id, sus_b.target_id)
    assert a.outputs[-1].target_id == b.outputs[-1].target_id == one
    assert len(a.state.targets) == len(b.state.targets) == 1
    orbit(a, lambda i: (seen(*TARGET),))
    (confirmed,) = a.alerts(AlertKind.CONFIRMED)
    assert confirmed.target_id == one
    out = b.tick(dt_s=1.0, own=own(*_reference_xyz(b.outputs[-1])), alerts=(confirmed,))
    assert b.phase is Phase.IDENTIFY and out.target_id == one
    assert not b.alerts(AlertKind.CONFIRMED)  # b joined a's ring rather than make its own


def test_several_targets_second_seen_while_busy_is_inspected_next() -> None:
    second = (60.0, -5.0)
    runner = patrolling(CONFIG)
    trigger(runner)

    # while orbiting the first, the second stays in view for m frames
    def frames(i: int) -> tuple[Detection, ...]:
        return (seen(*TARGET), seen(*second)) if i < 10 else (seen(*TARGET),)

    orbit(runner, frames)
    suspected = runner.alerts(AlertKind.SUSPECTED)
    assert [s.target_id for s in suspected] == [make_target_id(1, 1), make_target_id(1, 2)]
    assert runner.phase is Phase.IDENTIFY
    radius = runner.outputs[-1].objective.ring.radius_m  # type: ignore[union-attr]
    while runner.phase is Phase.IDENTIFY:
        runner.tick(own=own(*_on_ring(TARGET, radius, 0.0)))
    # identified the first; the pending second comes before the patrol
    assert runner.phase is Phase.INSPECT
    assert runner.outputs[-1].target_id == make_target_id(1, 2)
    assert runner.outputs[-1].camera_target == pytest.approx((*second, 0.0))
    orbit(runner, lambda i: ())
    assert runner.phase is Phase.PATROL
    kinds = [(a.kind, a.target_id) for a in runner.alerts()]
    assert (AlertKind.IDENTIFIED, make_target_id(1, 1)) in kinds
    assert (AlertKind.DISMISSED, make_target_id(1, 2)) in kinds


def test_a_target_identified_by_teammates_ends_an_inspection() -> None:
    runner = patrolling(CONFIG)
    trigger(runner)
    tid = make_target_id(1, 1)
    runner.tick(
        dt_s=1.0,
        own=own(*_reference_xyz(runner.outputs[-1])),
        alerts=(alert(AlertKind.IDENTIFIED, make_target_id(4, 2), 30.5, 8.0, sender=4),),
    )
    assert runner.phase is Phase.PATROL
    assert runner.state.targets[0].target_id == tid  # T001 < T004
    assert runner.state.targets[0].status is TargetStatus.IDENTIFIED


def test_a_teammates_dismissal_does_not_stop_this_drone_from_looking() -> None:
    runner = patrolling(CONFIG)
    tid = make_target_id(2, 5)
    runner.tick(alerts=(alert(AlertKind.DISMISSED, tid, *TARGET, sender=2),))
    trigger(runner)
    assert runner.phase is Phase.INSPECT and runner.outputs[-1].target_id == tid
    orbit(runner, lambda i: (seen(*TARGET),))
    assert runner.phase is Phase.IDENTIFY
    (confirmed,) = runner.alerts(AlertKind.CONFIRMED)
    assert confirmed.target_id == tid


def test_dismissal_goes_to_a_pending_target_and_patrol_end_waits_for_pending_ones() -> None:
    from dataclasses import replace

    from companion.mission import TargetRecord

    second = (60.0, -5.0)
    runner = patrolling(CONFIG)
    trigger(runner)

    def frames(i: int) -> tuple[Detection, ...]:
        return (seen(*second),) if i < 10 else ()  # the first never again: a false positive

    orbit(runner, frames)  # both orbits, one after the other
    t1, t2 = make_target_id(1, 1), make_target_id(1, 2)
    kinds = [(a.kind, a.target_id) for a in runner.alerts()]
    assert kinds == [
        (AlertKind.SUSPECTED, t1),
        (AlertKind.SUSPECTED, t2),
        (AlertKind.DISMISSED, t1),
        (AlertKind.DISMISSED, t2),
    ]
    assert any(f"next: pending {t2}" in e for e in runner.events("mission"))
    assert runner.phase is Phase.PATROL

    # a pending target left when the patrol runs out is inspected before going home
    late = patrolling(CONFIG, at_tau_s=40.0)
    pending = TargetRecord(
        make_target_id(1, 9), 5.0, 5.0, 0.0, TargetStatus.SUSPECTED, 1, pending=True
    )
    late.state = replace(late.state, targets=(pending,))
    late.tick(dt_s=2.0, own=own(3.0, 0.0, ALT_M))
    assert late.phase is Phase.INSPECT and late.outputs[-1].target_id == make_target_id(1, 9)
    orbit(late, lambda i: ())
    assert late.phase is Phase.RETURN  # dismissed, and the patrol is over


def test_the_patrol_waits_while_the_vehicle_is_not_under_our_control() -> None:
    from companion.mission.types import VehicleStatus

    runner = patrolling(CONFIG, at_tau_s=6.0)
    lost = VehicleStatus(link_ok=True, ready=True, airborne=True, in_control=False)
    (px, py, pz, _), _ = PATROL.sample(runner.state.patrol_clock.tau_s(runner.t_s))  # type: ignore[union-attr]
    out = runner.tick(vehicle=lost, own=own(px, py, pz))
    tau_paused = out.patrol_time_s
    assert tau_paused is not None and not runner.state.patrol_clock.running  # type: ignore[union-attr]
    for _ in range(50):  # 5 s in the autopilot's hold: the patrol time does not advance
        out = runner.tick(vehicle=lost, own=own(px, py, pz))
        assert out.patrol_time_s == pytest.approx(tau_paused)
        assert out.objective is not None  # the agent still wants the vehicle back
    (qx, qy, qz, _), _ = PATROL.sample(tau_paused)
    out = runner.tick(own=own(qx, qy, qz))  # control back, at the point where it stopped
    out = runner.tick(dt_s=1.0, own=own(qx, qy, qz))
    assert out.objective is not None and out.objective.mode is ControlMode.TRACK
    assert out.patrol_time_s == pytest.approx(tau_paused + eased_s(1.0), abs=0.11)


def test_a_teammate_whose_straight_way_leaves_the_keep_in_is_not_recruited_yet() -> None:
    """An L-shaped keep-in (the area, and a launch corridor going south from its east end): a
    drone in the corridor would cut across the outside to reach a target in the west, so it
    declines; once its way is inside (later, or from the area) the repeated alert recruits it."""
    from companion.control import PolygonArea

    keep_in = PolygonArea(((0.0, 0.0), (200.0, 0.0), (200.0, -300.0), (160.0, -300.0),
                           (160.0, -40.0), (0.0, -40.0)))
    tid = make_target_id(3, 1)
    confirmed = alert(AlertKind.CONFIRMED, tid, 20.0, -20.0, sender=3, ring_radius_m=12.0)
    config = MissionConfig(drone_id=1, recruit_distance_m=1000.0, keep_in=keep_in)
    runner = patrolling(config)
    runner.tick(own=own(180.0, -250.0), alerts=(confirmed,))
    assert runner.phase is Phase.PATROL
    runner.tick(own=own(180.0, -30.0), alerts=(confirmed,))
    assert runner.phase is Phase.IDENTIFY


def test_a_far_recruit_flies_straight_to_the_ring_then_takes_its_place_on_it() -> None:
    tid = make_target_id(3, 1)
    confirmed = alert(AlertKind.CONFIRMED, tid, 200.0, 0.0, sender=3, ring_radius_m=12.0)
    runner = patrolling(MissionConfig(drone_id=1, recruit_distance_m=1000.0))
    out = runner.tick(own=own(0.0, 0.0), alerts=(confirmed,))
    assert runner.phase is Phase.IDENTIFY and out.objective is not None
    assert out.objective.mode is ControlMode.GOTO
    ref = out.objective.reference
    assert ref is not None and (ref.x_m, ref.y_m) == pytest.approx((188.0, 0.0))
    assert out.camera_target == (200.0, 0.0, 0.0)
    out = runner.tick(own=own(185.0, 0.0))
    assert out.objective is not None and out.objective.mode is ControlMode.RING
