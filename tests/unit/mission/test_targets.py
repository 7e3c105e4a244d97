"""The target book: association by distance, one id per survivor, status only moves forward."""

from __future__ import annotations

from itertools import permutations

from companion.mission import TargetStatus
from companion.mission import targets as book
from swarmcore.wire import AlertKind, make_target_id

from .helpers import alert

A, B, C = make_target_id(1, 1), make_target_id(2, 1), make_target_id(3, 4)


def test_alerts_near_each_other_are_one_target_with_the_smallest_id_in_any_order() -> None:
    alerts = [
        alert(AlertKind.SUSPECTED, B, 30.0, 8.0, sender=2),
        alert(AlertKind.SUSPECTED, A, 31.0, 7.0, sender=1),
        alert(AlertKind.CONFIRMED, C, 29.5, 8.5, sender=3),
    ]
    results = set()
    for order in permutations(alerts):
        targets: tuple[book.TargetRecord, ...] = ()
        for a in order:
            targets, _ = book.absorb_alert(targets, a, association_radius_m=6.0)
        assert len(targets) == 1
        (record,) = targets
        results.add((record.target_id, record.status, record.ids))
    assert results == {(A, TargetStatus.CONFIRMED, frozenset({A, B, C}))}


def test_far_apart_alerts_are_separate_targets() -> None:
    targets, _ = book.absorb_alert((), alert(AlertKind.SUSPECTED, A, 0.0, 0.0, 1), 6.0)
    targets, _ = book.absorb_alert(targets, alert(AlertKind.SUSPECTED, B, 50.0, 0.0, 2), 6.0)
    assert [t.target_id for t in targets] == [A, B]
    assert book.canonical(targets, B) == B and book.find(targets, "T009-0009") is None


def test_status_moves_forward_only() -> None:
    def status_after(*kinds: AlertKind) -> TargetStatus:
        targets: tuple[book.TargetRecord, ...] = ()
        for kind in kinds:
            targets, record = book.absorb_alert(targets, alert(kind, A, 0.0, 0.0, 2), 6.0)
        return record.status

    assert status_after(AlertKind.SUSPECTED, AlertKind.DISMISSED) is TargetStatus.DISMISSED
    assert status_after(AlertKind.DISMISSED, AlertKind.SUSPECTED) is TargetStatus.DISMISSED
    assert status_after(AlertKind.DISMISSED, AlertKind.CONFIRMED) is TargetStatus.CONFIRMED
    assert status_after(AlertKind.CONFIRMED, AlertKind.DISMISSED) is TargetStatus.CONFIRMED
    assert status_after(AlertKind.IDENTIFIED, AlertKind.CONFIRMED) is TargetStatus.IDENTIFIED


def test_confirmed_position_replaces_a_suspicion() -> None:
    targets, _ = book.absorb_alert((), alert(AlertKind.SUSPECTED, A, 30.0, 8.0, 1), 6.0)
    targets, record = book.absorb_alert(
        targets, alert(AlertKind.CONFIRMED, A, 31.0, 9.0, 1, ring_radius_m=12.0), 6.0
    )
    assert (record.x_m, record.y_m, record.ring_radius_m) == (31.0, 9.0, 12.0)
