"""The drone side of signed plan offers: trust on first use of the plan's key, the pin, and
offers refused before they are read as plans."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from companion.comms.plan_intake import PlanCache, PlanRejected, _OfferAuth, validate_offer
from groundstation.distribute import make_offer, with_key
from swarmcore.auth import Signer
from swarmcore.errors import ConfigError, PlanError
from swarmcore.wire import Channel, Keys, PlanOffer
from tests.support.keys import memory_signer
from tests.unit.distribution.plans import make_plan

KEY = Keys("dtest").drone(1, Channel.PLAN)


def offer(signer: Signer, plan_key: str | None) -> PlanOffer:
    """Drone 1's offer of a plan naming `plan_key`, signed by `signer` for drone 1's key."""
    plan = make_plan(2)
    if plan_key is not None:
        plan = with_key(plan, plan_key)
    return signer.sign(make_offer(plan, 1), KEY)


def test_first_plan_trusts_the_key_it_names_and_later_ones_need_the_pin() -> None:
    gs = memory_signer()
    auth = _OfferAuth(None, 1)
    verified = auth.check(KEY, offer(gs, gs.public_key_hex))
    assert verified is not None and verified.key_hex == gs.public_key_hex
    pinned = _OfferAuth(gs.public_key_hex, 1)
    intruder = memory_signer()
    assert pinned.check(KEY, offer(intruder, intruder.public_key_hex)) is None
    assert pinned.check(KEY, offer(gs, None)) is not None  # the pinned key need not be named
    assert pinned.refused == {"bad_signature": 1}


def test_offers_without_a_key_or_signature_or_for_another_drone_are_refused() -> None:
    gs = memory_signer()
    auth = _OfferAuth(None, 1)
    assert auth.check(KEY, offer(gs, None)) is None  # nothing to trust
    unsigned = make_offer(with_key(make_plan(2), gs.public_key_hex), 1)
    assert auth.check(KEY, unsigned) is None
    other = memory_signer()
    assert auth.check(KEY, offer(gs, other.public_key_hex)) is None  # names a key it is not
    for_two = gs.sign(make_offer(with_key(make_plan(2), gs.public_key_hex), 2),
                      Keys("dtest").drone(2, Channel.PLAN))
    assert auth.check(KEY, for_two) is None
    assert auth.refused == {"no_trusted_key": 1, "unsigned": 1, "bad_signature": 1,
                            "wrong_target": 1}


def test_a_replayed_offer_is_refused() -> None:
    gs = memory_signer()
    auth = _OfferAuth(gs.public_key_hex, 1)
    signed = offer(gs, gs.public_key_hex)
    assert auth.check(KEY, signed) is not None
    assert auth.check(KEY, signed) is None and auth.refused == {"replayed": 1}


def test_validate_offer_names_the_trusted_key_and_refuses_another() -> None:
    gs, other = memory_signer(), memory_signer()
    plan = validate_offer(make_offer(make_plan(2), 1), 1, gs.public_key_hex)
    assert plan.ground_station_key == gs.public_key_hex
    with pytest.raises(PlanRejected, match="names ground station key"):
        validate_offer(make_offer(with_key(make_plan(2), other.public_key_hex), 1), 1,
                       gs.public_key_hex)


def test_the_pin_is_kept_beside_the_cache_0600(tmp_path: Path) -> None:
    cache = PlanCache(tmp_path / "plan_drone1.yaml")
    assert cache.load_pin() is None
    key = memory_signer().public_key_hex
    cache.save_pin(key)
    assert cache.pin_path == tmp_path / "plan_drone1.gs_key"
    assert os.stat(cache.pin_path).st_mode & 0o777 == 0o600
    assert cache.load_pin() == key
    cache.pin_path.write_text("garbage\n")
    with pytest.raises(ConfigError, match="not hex"):
        cache.load_pin()


def test_distribute_refuses_a_plan_naming_another_key() -> None:
    plan = with_key(make_plan(2), memory_signer().public_key_hex)
    with pytest.raises(PlanError, match="names ground station key"):
        with_key(plan, memory_signer().public_key_hex)
