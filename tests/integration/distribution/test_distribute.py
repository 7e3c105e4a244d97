"""Plan distribution over real zenoh sessions on loopback: the ground station in this process
(or as `groundstation distribute`), each drone a real `companion` process started without
--plan. Multicast scouting off, explicit tcp/127.0.0.1 endpoints on free ports."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import pytest

from groundstation import distribute as distribute_module
from groundstation.distribute import Delivery, DeliveryStatus, distribute, with_key
from swarmcore.bus import Bus, BusConfig
from swarmcore.plan import Plan, drone_digest, load_plan, save_plan
from swarmcore.wire import Channel, Keys, PlanAck, PlanOffer, WireDecoder, encode
from tests.integration.distribution.helpers import ROOT, Companion
from tests.support.comms import ep
from tests.support.keys import gs_auth, gs_signer, node_key_args
from tests.support.keys import keyed as with_node_keys
from tests.support.waits import wait_until_async
from tests.unit.distribution.plans import make_plan

pytestmark = pytest.mark.integration


def start_record(companion: Companion) -> dict[str, object]:
    """The agent's first flight-log record (written when it starts flying its plan)."""
    path = companion.log_dir / f"drone{companion.sysid}.jsonl"
    return dict(json.loads(path.read_text().splitlines()[0]))


async def test_cli_distributes_to_two_companions_which_then_fly_it_and_guard_it(
    tmp_path: Path,
    companions: list[Companion],
    unused_tcp_port_factory: Callable[[], int],
    unused_udp_port_factory: Callable[[], int],
) -> None:
    plan = with_node_keys(make_plan(2), tmp_path)
    signer = gs_signer(tmp_path)
    keyed = with_key(plan, signer.public_key_hex)  # what the drones hold: the plan and the key
    plan_dir = tmp_path / "plan"
    plan_dir.mkdir()
    save_plan(plan, plan_dir / "plan.yaml")
    ports = {s: unused_tcp_port_factory() for s in (1, 2)}
    for sysid in (1, 2):
        companions.append(await Companion.start(
            sysid, tmp_path, listen=ports[sysid], udp=unused_udp_port_factory(), connect=[]))

    # the operator's command: exit 0 and a table saying both hold their plan
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    gs = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "groundstation.cli", "distribute", str(plan_dir),
        *[a for p in ports.values() for a in ("--connect", ep(p))],
        "--listen", ep(unused_tcp_port_factory()), "--timeout", "30",
        "--key-dir", str(tmp_path / "keys"),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, env=env, cwd=ROOT,
    )
    out, err = await asyncio.wait_for(gs.communicate(), 40)
    assert gs.returncode == 0, err.decode()
    table = out.decode().splitlines()
    assert any(line.startswith("mission dtest: 2/2 drones hold their plan") for line in table)
    for sysid in (1, 2):
        row = next(line.split() for line in table if line.split()[:2] == [str(sysid), "accepted"])
        assert row[3] == drone_digest(plan, sysid)[:12]

    # each drone kept the plan it acknowledged, and its agent flies exactly that plan
    for companion in companions:
        assert load_plan(companion.cache) == keyed
        assert companion.cache.with_name(companion.cache.stem + ".gs_key").read_text().strip() \
            == signer.public_key_hex  # pinned
        await wait_until_async("the agent's flight log",
                               lambda c=companion: (c.log_dir / f"drone{c.sysid}.jsonl").exists()
                               and bool((c.log_dir / f"drone{c.sysid}.jsonl").read_text()), 15)
        record = start_record(companion)
        assert record["kind"] == "start"
        assert record["digest"] == drone_digest(plan, companion.sysid)
        assert record["mission_id"] == "dtest"

    # while they fly: the same plan is acknowledged again, another is refused with the reason
    config = BusConfig(
        listen=[ep(unused_tcp_port_factory())], connect=[ep(p) for p in ports.values()]
    )
    async with Bus.open(config) as bus:
        again = await distribute(bus, plan, signer=signer, auth=gs_auth(tmp_path, plan),
                                timeout_s=20, resend_s=0.3)
        assert again.ok, again.deliveries
        other = with_node_keys(make_plan(2, knots=9), tmp_path)
        refused = await distribute(bus, other, signer=signer, auth=gs_auth(tmp_path, other),
                                timeout_s=20, resend_s=0.3)
    assert not refused.ok and not refused.timed_out
    for sysid, delivery in refused.deliveries.items():
        assert delivery.status is DeliveryStatus.REJECTED
        assert delivery.reason == (
            f"mission in progress (flying plan {drone_digest(plan, sysid)[:12]})"
        )
    for companion in companions:
        assert load_plan(companion.cache) == keyed  # the refused plan did not replace it
        assert await companion.stop() == 1  # SIGTERM: "stopped by a signal"
        assert "mission ended: stopped by a signal" in companion.text()


async def test_late_joiner_and_restarted_drone_get_their_plan(
    tmp_path: Path,
    companions: list[Companion],
    unused_tcp_port_factory: Callable[[], int],
    unused_udp_port_factory: Callable[[], int],
) -> None:
    plan = with_node_keys(make_plan(2), tmp_path)
    signer = gs_signer(tmp_path)
    keys = Keys(plan.mission_id)
    gs_port = unused_tcp_port_factory()
    events: list[tuple[int, DeliveryStatus]] = []

    def note(delivery: Delivery) -> None:
        events.append((delivery.sysid, delivery.status))

    async with Bus.open(BusConfig(listen=[ep(gs_port)])) as bus:
        alive: set[int] = set()
        tokens = bus.subscribe_liveliness(keys.all_alive)

        def drain_tokens() -> bool:
            while (change := tokens.get_nowait()) is not None:
                sysid = keys.parse_alive(change.key)
                if sysid is not None:
                    (alive.add if change.alive else alive.discard)(sysid)
            return True

        job = asyncio.create_task(
            distribute(bus, plan, signer=signer, auth=gs_auth(tmp_path, plan),
                                timeout_s=40, resend_s=0.3, on_change=note)
        )
        first = await Companion.start(1, tmp_path, listen=unused_tcp_port_factory(),
                                      udp=unused_udp_port_factory(), connect=[gs_port])
        companions.append(first)
        await wait_until_async("drone 1's ack", lambda: (1, DeliveryStatus.ACCEPTED) in events, 20)
        # its agent is up (its token), then it is killed and starts again: the plan again
        await wait_until_async("drone 1's agent token", lambda: drain_tokens() and 1 in alive, 15)
        assert await first.stop(signal.SIGKILL) == -signal.SIGKILL
        events.clear()
        again = await Companion.start(1, tmp_path, listen=unused_tcp_port_factory(),
                                      udp=unused_udp_port_factory(), connect=[gs_port],
                                      tag="-restarted")
        companions.append(again)
        await wait_until_async("the restarted drone 1's ack",
                               lambda: (1, DeliveryStatus.ACCEPTED) in events, 20)
        assert not job.done()  # still waiting for drone 2
        late = await Companion.start(2, tmp_path, listen=unused_tcp_port_factory(),
                                     udp=unused_udp_port_factory(), connect=[gs_port])
        companions.append(late)
        result = await asyncio.wait_for(job, 40)
        tokens.close()
    assert result.ok, result.deliveries
    assert result.deliveries[1].restarts == 1
    assert "accepted plan" in again.text() and "(from the offer)" in again.text()
    assert load_plan(late.cache) == with_key(plan, signer.public_key_hex)


async def test_wrong_digest_is_rejected_with_its_reason_and_the_drone_waits_on(
    tmp_path: Path,
    companions: list[Companion],
    unused_tcp_port_factory: Callable[[], int],
    unused_udp_port_factory: Callable[[], int],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    plan = with_node_keys(make_plan(1), tmp_path)
    signer = gs_signer(tmp_path)
    keys = Keys(plan.mission_id)
    gs_port = unused_tcp_port_factory()
    async with Bus.open(BusConfig(listen=[ep(gs_port)])) as bus:
        drone = await Companion.start(1, tmp_path, listen=unused_tcp_port_factory(),
                                      udp=unused_udp_port_factory(), connect=[gs_port])
        companions.append(drone)
        # an offer whose digest does not match its text, as a corrupted or mixed-up offer would
        real_make_offers = distribute_module.make_offers

        def tampered(p: Plan, sysids: Iterable[int] | None = None) -> dict[int, PlanOffer]:
            offers = real_make_offers(p, sysids)
            return {s: o.model_copy(update={"digest": "f" * 64}) for s, o in offers.items()}

        monkeypatch.setattr(distribute_module, "make_offers", tampered)
        bad = await distribute(bus, plan, signer=signer, auth=gs_auth(tmp_path, plan),
                                timeout_s=20, resend_s=0.3)
        monkeypatch.undo()
        delivery = bad.deliveries[1]
        assert not bad.ok and delivery.status is DeliveryStatus.REJECTED
        assert delivery.reason == (
            f"digest mismatch: offer says ffffffffffff, plan text gives "
            f"{drone_digest(plan, 1)[:12]}"
        )
        assert not drone.cache.exists()  # nothing saved from a rejected offer
        # garbage on its plan key changes nothing; the right offer is then accepted
        bus.put(keys.drone(1, Channel.PLAN), b"\x00not json")
        good = await distribute(bus, plan, signer=signer, auth=gs_auth(tmp_path, plan),
                                timeout_s=20, resend_s=0.3)
    assert good.ok
    assert load_plan(drone.cache) == with_key(plan, signer.public_key_hex)
    assert "rejected: digest mismatch" in drone.text()


async def test_no_offer_in_time_is_a_clear_error_and_a_cached_plan_is_reused(
    tmp_path: Path,
    unused_tcp_port_factory: Callable[[], int],
    unused_udp_port_factory: Callable[[], int],
) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    base = [sys.executable, "-m", "companion.cli", "--sysid", "1",
            "--link", f"udpin:127.0.0.1:{unused_udp_port_factory()}",
            "--log-dir", str(tmp_path), "--listen", ep(unused_tcp_port_factory()),
            "--plan-wait", "0.5", *node_key_args(tmp_path, 1)]
    proc = await asyncio.create_subprocess_exec(
        *base, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, env=env, cwd=ROOT)
    _, err = await asyncio.wait_for(proc.communicate(), 30)
    assert proc.returncode == 1
    assert err.decode().strip().splitlines()[-1] == (
        f"companion: no plan offer accepted for drone 1 within 0.5 s and no cached plan at "
        f"{tmp_path / 'plan_drone1.yaml'}"
    )
    # with a cached plan, --reuse-plan flies it at once
    plan = with_node_keys(make_plan(1), tmp_path)
    save_plan(plan, tmp_path / "plan_drone1.yaml")
    proc = await asyncio.create_subprocess_exec(
        *base, "--reuse-plan", "--log-level", "INFO",
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, env=env, cwd=ROOT)
    log = tmp_path / "drone1.jsonl"
    try:
        await wait_until_async("the flight log", lambda: log.exists() and bool(log.read_text()), 20)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = await asyncio.wait_for(proc.communicate(), 20)
    assert json.loads(log.read_text().splitlines()[0])["digest"] == drone_digest(plan, 1)
    assert "(from the cache)" in err.decode()


def test_bad_intake_flags_are_one_line_errors() -> None:
    from companion.cli import main

    assert main(["--sysid", "1", "--link", "udpin:127.0.0.1:1", "--plan-wait", "0"]) == 2
    assert main(["--sysid", "1", "--link", "udpin:127.0.0.1:1", "--mission", "a/b"]) == 2


def test_decoder_sees_acks_on_their_keys() -> None:
    keys = Keys("dtest")
    ack = PlanAck(sender=1, t_s=0.0, digest="a" * 64, accepted=False, reason="x")
    assert WireDecoder(keys).decode(keys.drone(1, Channel.PLAN_ACK), encode(ack)) == ack
