"""Retry bookkeeping of the distribution: who is due an offer, answers, liveliness."""

from __future__ import annotations

import pytest

from groundstation.distribute import (
    Delivery,
    DeliveryStatus,
    DistributionResult,
    DistributionTracker,
    render_table,
)
from swarmcore.wire import PlanAck

D1, D2 = "a" * 64, "b" * 64


def ack(sender: int, digest: str, accepted: bool = True, reason: str = "") -> PlanAck:
    return PlanAck(sender=sender, t_s=0.0, digest=digest, accepted=accepted, reason=reason)


def tracker(resend_s: float = 1.0) -> DistributionTracker:
    return DistributionTracker({1: D1, 2: D2}, resend_s=resend_s)


def test_everyone_is_due_at_first_then_again_only_after_the_interval() -> None:
    t = tracker(resend_s=1.0)
    assert t.due(0.0) == [1, 2]
    t.offered(1, 0.0)
    t.offered(2, 0.0)
    assert t.due(0.5) == []
    assert t.due(0.999) == []
    assert t.due(1.0) == [1, 2]
    t.offered(1, 1.0)
    assert t.due(1.5) == [2]
    assert t.deliveries[1].offers == 2 and t.deliveries[1].status is DeliveryStatus.OFFERED


def test_an_accepted_drone_is_no_longer_offered_and_finishing_needs_everyone() -> None:
    t = tracker()
    t.offered(1, 0.0)
    t.offered(2, 0.0)
    assert t.acknowledged(ack(1, D1), 0.2)
    assert t.deliveries[1].status is DeliveryStatus.ACCEPTED
    assert t.due(5.0) == [2]
    assert not t.finished
    assert t.acknowledged(ack(2, D2), 0.3)
    assert t.finished and t.all_accepted and t.due(10.0) == []


def test_a_rejection_is_an_answer_with_its_reason() -> None:
    t = tracker()
    t.offered(1, 0.0)
    t.offered(2, 0.0)
    t.acknowledged(ack(1, D1), 0.1)
    t.acknowledged(ack(2, D2, accepted=False, reason="digest mismatch: x"), 0.1)
    assert t.finished and not t.all_accepted
    assert t.deliveries[2].status is DeliveryStatus.REJECTED
    assert t.deliveries[2].reason == "digest mismatch: x"


def test_answers_about_another_digest_or_drone_or_before_any_offer_are_ignored() -> None:
    t = tracker()
    assert not t.acknowledged(ack(1, D1), 0.0)  # nothing offered yet: not an answer to us
    t.offered(1, 0.0)
    assert not t.acknowledged(ack(1, D2), 0.1)  # drone 1 answers about another plan
    assert not t.acknowledged(ack(3, D1), 0.1)  # not a drone of this distribution
    assert t.deliveries[1].status is DeliveryStatus.OFFERED


def test_a_token_appearing_makes_an_unanswered_drone_due_at_once() -> None:
    t = tracker(resend_s=10.0)
    t.offered(1, 0.0)
    t.offered(2, 0.0)
    assert t.due(1.0) == []
    assert t.liveliness(2, True)
    assert t.due(1.0) == [2]


def test_a_token_appearing_for_an_answered_drone_changes_nothing() -> None:
    t = tracker()
    t.offered(1, 0.0)
    t.acknowledged(ack(1, D1), 0.1)
    assert not t.liveliness(1, True)  # e.g. its agent's token after the plan intake
    assert t.deliveries[1].status is DeliveryStatus.ACCEPTED


def test_an_answered_drone_that_vanishes_waits_again_and_is_offered_again() -> None:
    t = tracker(resend_s=10.0)
    t.offered(1, 0.0)
    t.acknowledged(ack(1, D1), 0.1)
    t.liveliness(1, True)
    assert t.liveliness(1, False)  # killed or restarted
    d = t.deliveries[1]
    assert d.status is DeliveryStatus.OFFERED and d.restarts == 1 and not d.alive
    assert 1 in t.due(0.2)
    t.offered(1, 0.2)
    t.acknowledged(ack(1, D1), 0.3)
    assert d.status is DeliveryStatus.ACCEPTED


def test_liveliness_of_unknown_drones_is_ignored() -> None:
    t = tracker()
    assert not t.liveliness(9, True)
    assert sorted(t.deliveries) == [1, 2]


def test_resend_must_be_positive() -> None:
    with pytest.raises(ValueError):
        DistributionTracker({1: D1}, resend_s=0.0)


def test_table_lists_every_drone_with_status_and_reason() -> None:
    deliveries = {
        1: Delivery(1, D1, DeliveryStatus.ACCEPTED, offers=1),
        2: Delivery(2, D2, DeliveryStatus.REJECTED, offers=2, reason="mission in progress"),
        3: Delivery(3, "c" * 64, DeliveryStatus.OFFERED, offers=5),
    }
    result = DistributionResult("m1", deliveries, 3.0, timed_out=True)
    text = render_table(result)
    lines = text.splitlines()
    assert lines[0].startswith("mission m1: 1/3 drones hold their plan")
    assert "accepted" in lines[2] and lines[2].split()[0] == "1"
    assert "rejected" in lines[3] and "mission in progress" in lines[3]
    assert "offered" in lines[4] and "no answer" in lines[4] and "cccccccccccc" in lines[4]
    assert not result.ok and result.missing == [2, 3] and result.accepted == [1]
