"""Plan offers: what each drone is sent, its digest, and the wire's size limit."""

from __future__ import annotations

import pytest

from groundstation.distribute import make_offer, make_offers, offer_yaml
from swarmcore.errors import PlanError
from swarmcore.plan import drone_digest, plan_digest, plan_from_yaml
from swarmcore.wire import MAX_PAYLOAD_BYTES, Channel, Keys, PlanOffer, WireDecoder, encode
from tests.unit.distribution.plans import make_plan


def test_offer_text_reads_back_as_the_same_plan() -> None:
    plan = make_plan(3, 12)
    again = plan_from_yaml(offer_yaml(plan))
    assert again == plan
    assert plan_digest(again) == plan_digest(plan)


def test_small_plan_offers_carry_the_whole_plan_and_the_drone_digest() -> None:
    plan = make_plan(3, 12)
    offers = make_offers(plan)
    assert sorted(offers) == [1, 2, 3]
    for sysid, offer in offers.items():
        assert offer.drone_id == sysid and offer.sender == 0
        assert offer.mission_id == plan.mission_id
        carried = plan_from_yaml(offer.plan_text)
        assert carried == plan  # teammates' parts too: the keep-in is the swarm's
        assert offer.digest == drone_digest(plan, sysid) == drone_digest(carried, sysid)
    assert len({o.digest for o in offers.values()}) == 3  # each drone acknowledges its own part


def test_offer_passes_the_wire_decoder_on_its_key() -> None:
    plan = make_plan(2, 8)
    offer = make_offer(plan, 2, seq=7)
    keys = Keys(plan.mission_id)
    decoded = WireDecoder(keys).decode(keys.drone(2, Channel.PLAN), encode(offer))
    assert isinstance(decoded, PlanOffer) and decoded.seq == 7 and decoded == offer


def test_large_plan_offers_cut_teammates_trajectories_and_keep_the_digest() -> None:
    plan = make_plan(40, 800)  # about 1.5 MB of YAML: over the 1 MiB limit
    assert len(plan.model_dump_json()) > MAX_PAYLOAD_BYTES
    offers = make_offers(plan, [1, 7])
    for sysid, offer in offers.items():
        assert len(encode(offer)) <= MAX_PAYLOAD_BYTES
        carried = plan_from_yaml(offer.plan_text)
        assert carried.drone(sysid) == plan.drone(sysid)  # its own part, whole
        assert offer.digest == drone_digest(plan, sysid) == drone_digest(carried, sysid)
        assert sorted(carried.drones) == sorted(plan.drones)
        for other, entry in carried.drones.items():
            if other == sysid:
                continue
            full = plan.drone(other)
            assert entry.region == full.region and entry.start_m == full.start_m
            assert entry.trajectory.knots == [full.trajectory.knots[0], full.trajectory.knots[-1]]


def test_a_drone_part_too_large_for_the_wire_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("groundstation.distribute.MAX_PAYLOAD_BYTES", 8000)
    plan = make_plan(3, 200)  # each drone's own trajectory alone is over the (lowered) limit
    with pytest.raises(PlanError, match="drone 1 exceeds the wire's limit of 8000 bytes"):
        make_offers(plan)


def test_reduction_is_per_drone_and_only_when_needed(monkeypatch: pytest.MonkeyPatch) -> None:
    plan = make_plan(3, 30)
    whole = len(encode(make_offer(plan, 1)))
    monkeypatch.setattr("groundstation.distribute.MAX_PAYLOAD_BYTES", whole - 1)
    offers = make_offers(plan)
    for sysid, offer in offers.items():
        carried = plan_from_yaml(offer.plan_text)
        assert len(encode(offer)) < whole
        assert carried.drone(sysid) == plan.drone(sysid)
        assert all(len(carried.drone(o).trajectory.knots) == 2 for o in (1, 2, 3) if o != sysid)


def test_offer_for_a_drone_not_in_the_plan_is_refused() -> None:
    with pytest.raises(PlanError, match="no drone 9"):
        make_offers(make_plan(2), [9])
