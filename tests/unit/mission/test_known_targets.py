"""A restarted companion's mission machine with the targets its teammates told it of (the
alerts `DroneComms` makes of their answers): a known survivor seen again starts nothing new,
and a new survivor gets an id that is not taken yet."""

from __future__ import annotations

from companion.mission import MissionConfig
from swarmcore.wire import AlertKind, Phase, make_target_id

from .helpers import Runner, alert, patrolling, seen

CONFIG = MissionConfig(drone_id=1)
TARGET = (30.0, 8.0)
T1 = make_target_id(1, 1)


def fly_over(runner: Runner, where: tuple[float, float], frames: int = 40) -> None:
    for _ in range(frames):
        runner.tick(detections=(seen(*where),))


def test_a_known_target_seen_again_is_not_announced_as_new() -> None:
    for kind in (AlertKind.CONFIRMED, AlertKind.IDENTIFIED):
        runner = patrolling(CONFIG)
        runner.tick(alerts=(alert(kind, T1, *TARGET, sender=2, detector=1),))  # learned
        fly_over(runner, TARGET)
        assert not runner.alerts(AlertKind.SUSPECTED), kind
        assert runner.phase is not Phase.INSPECT, kind
    # (a teammate's dismissal is looked at again, as it always was: DroneComms cannot tell
    # the machine that the dismissal was this drone's own, before its restart)
    # without it, the same frames start Phase 2 with a SUSPECTED of the same survivor
    runner = patrolling(CONFIG)
    fly_over(runner, TARGET)
    assert [a.target_id for a in runner.alerts(AlertKind.SUSPECTED)] == [T1]


def test_a_new_target_skips_the_ids_already_known() -> None:
    runner = patrolling(CONFIG)
    runner.tick(alerts=(alert(AlertKind.IDENTIFIED, T1, *TARGET, sender=2, detector=1),))
    fly_over(runner, (80.0, -6.0))
    [suspected] = runner.alerts(AlertKind.SUSPECTED)
    assert suspected.target_id == make_target_id(1, 2)
    assert {t.target_id for t in runner.state.targets} == {T1, make_target_id(1, 2)}
