"""The drone side: offer validation, the plan cache, answers while flying."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from companion.comms.plan_intake import (
    PlanCache,
    PlanRejected,
    answer_in_flight,
    validate_offer,
)
from groundstation.distribute import make_offer
from swarmcore.plan import drone_digest, plan_to_yaml
from tests.unit.distribution.plans import make_plan


def test_a_good_offer_gives_its_plan() -> None:
    plan = make_plan(2)
    assert validate_offer(make_offer(plan, 2), 2) == plan


def test_offer_for_another_drone_is_rejected() -> None:
    plan = make_plan(2)
    with pytest.raises(PlanRejected, match="offer is for drone 1, this is drone 2"):
        validate_offer(make_offer(plan, 1), 2)


def test_a_wrong_digest_is_rejected_naming_both() -> None:
    plan = make_plan(2)
    offer = make_offer(plan, 1)
    bad = offer.model_copy(update={"digest": "0" * 64})
    with pytest.raises(PlanRejected) as info:
        validate_offer(bad, 1)
    assert info.value.reason == (
        f"digest mismatch: offer says 000000000000, plan text gives {offer.digest[:12]}"
    )


def test_text_of_another_drone_part_is_a_digest_mismatch() -> None:
    plan = make_plan(2)
    changed = plan.model_copy(update={"drones": {1: plan.drone(1).model_copy(
        update={"start_m": (1.0, 2.0)}), 2: plan.drone(2)}})
    offer = make_offer(plan, 1).model_copy(update={"plan_text": plan_to_yaml(changed)})
    with pytest.raises(PlanRejected, match="digest mismatch"):
        validate_offer(offer, 1)
    # a teammate's part differing does not change drone 1's digest
    other = plan.model_copy(update={"drones": {1: plan.drone(1), 2: plan.drone(2).model_copy(
        update={"start_m": (5.0, 5.0)})}})
    offer = make_offer(plan, 1).model_copy(update={"plan_text": plan_to_yaml(other)})
    assert validate_offer(offer, 1) == other


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("{{{ not yaml", "plan does not load: plan is not valid YAML"),
        ("- a list", "plan does not load: plan must be a YAML mapping"),
        ("format_version: 9\n", "plan does not load: unsupported plan format_version 9"),
    ],
)
def test_text_that_is_not_a_plan_is_rejected(text: str, reason: str) -> None:
    offer = make_offer(make_plan(1), 1).model_copy(update={"plan_text": text})
    with pytest.raises(PlanRejected) as info:
        validate_offer(offer, 1)
    assert info.value.reason.startswith(reason)
    assert len(info.value.reason) <= 500  # fits a PlanAck


def test_plan_without_this_drone_is_rejected() -> None:
    plan = make_plan(2)
    only_one = plan.model_copy(update={"drones": {1: plan.drone(1)}})
    offer = make_offer(plan, 2).model_copy(update={"plan_text": plan_to_yaml(only_one)})
    with pytest.raises(PlanRejected, match=r"no entry for drone 2 \(has \[1\]\)"):
        validate_offer(offer, 2)


def test_plan_of_another_mission_is_rejected() -> None:
    plan = make_plan(1)
    offer = make_offer(plan, 1).model_copy(update={"mission_id": "other"})
    with pytest.raises(PlanRejected, match="plan is of mission 'dtest', offer of 'other'"):
        validate_offer(offer, 1)


def test_in_flight_only_the_plan_in_use_is_acknowledged() -> None:
    plan = make_plan(2)
    assert answer_in_flight(make_offer(plan, 1), plan, 1) == (True, "")
    new = make_plan(2, knots=9)
    accepted, reason = answer_in_flight(make_offer(new, 1), plan, 1)
    assert not accepted
    assert reason == f"mission in progress (flying plan {drone_digest(plan, 1)[:12]})"


def test_cache_round_trip_and_checks(tmp_path: Path) -> None:
    cache = PlanCache.default(tmp_path / "logs", 2)
    assert cache.path == tmp_path / "logs" / "plan_drone2.yaml"
    assert cache.load(2) is None  # nothing yet
    plan = make_plan(2)
    cache.save(plan)
    assert cache.load(2) == plan
    assert cache.load(2, mission="dtest") == plan
    assert cache.load(2, mission="other") is None
    assert cache.load(3) is None  # the plan has no drone 3
    assert [p.name for p in cache.path.parent.iterdir()] == ["plan_drone2.yaml"]  # no temp left


def test_a_corrupt_cache_is_not_used(tmp_path: Path) -> None:
    cache = PlanCache(tmp_path / "plan.yaml")
    cache.path.write_text("format_version: 1\nmission_id: [")
    assert cache.load(1) is None


def test_cache_save_is_atomic_a_failed_write_keeps_the_old_plan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = PlanCache(tmp_path / "plan.yaml")
    old = make_plan(1)
    cache.save(old)

    def boom(fd: int) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        cache.save(make_plan(1, knots=5))
    assert cache.load(1) == old
    assert [p.name for p in tmp_path.iterdir()] == ["plan.yaml"]


def test_an_offer_this_drone_cannot_fly_is_refused_with_the_plancheck_reason() -> None:
    from companion.motion import VelocityEnvelope

    plan = make_plan(2)
    slow = VelocityEnvelope(max_horizontal_m_s=2.0)  # the plan cruises faster than this airframe
    with pytest.raises(PlanRejected) as info:
        validate_offer(make_offer(plan, 1), 1, envelope=slow)
    assert info.value.reason.startswith("plan refused: ")
    assert "2.0 m/s" in info.value.reason
