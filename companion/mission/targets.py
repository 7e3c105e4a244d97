"""This drone's book of targets: association, canonical ids, status precedence. Pure functions.

Two drones that see one survivor make one target: a report (alert or detection) within
`association_radius_m` of a known target is that target; when two ids meet, every node keeps the
smallest (`swarmcore.wire.canonical_target_id`), so all converge on the same id whatever order
the alerts arrive in. Status only moves forward: SUSPECTED -> CONFIRMED -> IDENTIFIED, or
SUSPECTED -> DISMISSED; a CONFIRMED report overrides a DISMISSED one (someone else saw it).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

from companion.mission.types import TargetRecord, TargetStatus
from swarmcore.wire import AlertKind, TargetAlert, canonical_target_id

_RANK = {
    TargetStatus.DISMISSED: 0,
    TargetStatus.SUSPECTED: 1,
    TargetStatus.CONFIRMED: 2,
    TargetStatus.IDENTIFIED: 3,
}


def find(targets: Iterable[TargetRecord], target_id: str) -> TargetRecord | None:
    """The record that `target_id` names (as its id or as an alias)."""
    return next((t for t in targets if target_id in t.ids), None)


def canonical(targets: Iterable[TargetRecord], target_id: str) -> str:
    record = find(targets, target_id)
    return record.target_id if record else target_id


def nearest(
    targets: Iterable[TargetRecord], x_m: float, y_m: float, radius_m: float
) -> TargetRecord | None:
    best: tuple[float, str, TargetRecord] | None = None
    for t in targets:
        d_m = math.hypot(t.x_m - x_m, t.y_m - y_m)
        if d_m <= radius_m and (best is None or (d_m, t.target_id) < best[:2]):
            best = (d_m, t.target_id, t)
    return best[2] if best else None


def _merged_status(old: TargetStatus, new: TargetStatus) -> TargetStatus:
    if old is TargetStatus.DISMISSED and new is TargetStatus.SUSPECTED:
        return old  # a fresh suspicion does not undo a dismissal ...
    if new is TargetStatus.DISMISSED:
        return new if old is TargetStatus.SUSPECTED else old  # ... nor a dismissal a confirmation
    return new if _RANK[new] > _RANK[old] else old


def absorb_alert(
    targets: tuple[TargetRecord, ...], alert: TargetAlert, association_radius_m: float
) -> tuple[tuple[TargetRecord, ...], TargetRecord]:
    """The book with `alert` folded in, and the (possibly merged) record it now concerns."""
    status = TargetStatus(alert.kind.value)
    existing = find(targets, alert.target_id) or nearest(
        targets, alert.x_m, alert.y_m, association_radius_m
    )
    if existing is None:
        record = TargetRecord(
            alert.target_id,
            alert.x_m,
            alert.y_m,
            alert.z_m,
            status,
            alert.detector,
            ring_radius_m=alert.ring_radius_m,
        )
        return (*targets, record), record
    ids = existing.ids | {alert.target_id}
    new_status = _merged_status(existing.status, status)
    better_position = alert.kind in (AlertKind.CONFIRMED, AlertKind.IDENTIFIED)
    record = replace(
        existing,
        target_id=canonical_target_id(ids),
        aliases=frozenset(ids - {canonical_target_id(ids)}),
        status=new_status,
        x_m=alert.x_m if better_position else existing.x_m,
        y_m=alert.y_m if better_position else existing.y_m,
        z_m=alert.z_m if better_position else existing.z_m,
        ring_radius_m=alert.ring_radius_m or existing.ring_radius_m,
        pending=existing.pending and new_status is TargetStatus.SUSPECTED,
    )
    return tuple(record if t is existing else t for t in targets), record


def upsert(targets: tuple[TargetRecord, ...], record: TargetRecord) -> tuple[TargetRecord, ...]:
    """The book with the record of the same id replaced (or added)."""
    if any(t.target_id == record.target_id for t in targets):
        return tuple(record if t.target_id == record.target_id else t for t in targets)
    return (*targets, record)
