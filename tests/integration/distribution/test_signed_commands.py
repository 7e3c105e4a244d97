"""Only the ground station's key commands the swarm: a companion flying its patrol against a
stub vehicle (real MAVLink, real zenoh sessions on loopback, the key made in the test's tmp
dir) ignores well-formed abort, return, start, resume and plan offers from a peer without that
key, a genuine command replayed from another session and one signed too long ago; it obeys a
genuine signed return. A drone waiting for its plan with `--gs-key` does not answer an offer
signed by another key and accepts the genuine one."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from groundstation.distribute import make_offer, with_key
from groundstation.operate import command_message, send_command, start_message
from swarmcore.auth import WINDOW_S, Signer
from swarmcore.bus import Bus, BusConfig, QueueMode
from swarmcore.wire import Channel, CommandKind, Keys, MissionCommand, MissionStart, encode
from tests.support.comms import ep
from tests.support.flight import Drone, Swarm
from tests.support.keys import gs_auth, gs_signer, keyed, memory_signer
from tests.support.plans import make_plan
from tests.support.waits import wait_until_async
from tests.unit.distribution.plans import make_plan as synthetic_plan

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]

SPEEDUP = 5.0
QUICK_BOOT = ["--ready-after-s", "5", "--prearm-after-s", "5"]
MISSION = "signed"
KEYS = Keys(MISSION)


async def wait_for_token(bus: Bus, sysid: int, timeout_s: float = 15.0) -> None:
    async with bus.subscribe_liveliness(KEYS.all_alive, history=True) as alive:
        async with asyncio.timeout(timeout_s):
            while (change := await alive.get()) is not None:
                if KEYS.parse_alive(change.key) == sysid and change.alive:
                    return
    pytest.fail(f"no liveliness token from drone {sysid}")


def commands(swarm: Swarm) -> list[str]:
    return [str(e["detail"]) for e in swarm.events(1, "command")]


def patrolling(swarm: Swarm) -> bool:
    ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
    return bool(ticks) and ticks[-1]["phase"] == "patrol" and ticks[-1]["command"] is not None


async def outsider_attacks(port: int, companion_port: int) -> int:
    """A plain zenoh peer that holds nothing of the mission: unsigned commands of every kind on
    the broadcast and the drone's key, commands and a plan offer signed by its own key (its plan
    naming that key). Returns the plan acknowledgements it got (none expected)."""
    intruder = memory_signer()
    config = BusConfig(listen=[ep(port)], connect=[ep(companion_port)])
    async with Bus.open(config) as bus:
        await wait_for_token(bus, 1)
        acks = bus.subscribe(KEYS.drone(1, Channel.PLAN_ACK), QueueMode.FIFO)
        messages: list[MissionStart | MissionCommand] = [
            start_message(time.time()),
            *[command_message(kind, "outsider") for kind in CommandKind],
        ]
        plan = with_key(synthetic_plan(1, mission=MISSION), intruder.public_key_hex)
        offer = make_offer(plan, 1)
        for _ in range(3):
            for key in (KEYS.broadcast_cmd, KEYS.drone(1, Channel.CMD)):
                for message in messages:
                    bus.put(key, encode(message.model_copy(update={"seq": 2**62})))
                    bus.put(key, encode(intruder.sign(message, key)))
            bus.put(KEYS.drone(1, Channel.PLAN), encode(offer))
            bus.put(KEYS.drone(1, Channel.PLAN),
                    encode(intruder.sign(offer, KEYS.drone(1, Channel.PLAN))))
            await asyncio.sleep(0.2)
        await asyncio.sleep(1.0)
        got = 0
        while acks.get_nowait() is not None:
            got += 1
        acks.close()
        return got


async def replays(
    gs: Signer, ports: tuple[int, int], companion_port: int, obeyed: Callable[[], bool]
) -> None:
    """A genuine start (harmless while patrolling) from the ground station's session, until
    `obeyed`; then the same bytes replayed from another session, and a genuine abort signed
    two windows ago."""
    key = KEYS.drone(1, Channel.CMD)
    start = gs.sign(start_message(time.time()), key)
    stale_signer = Signer(gs._key, wall=lambda: time.time() - 2 * WINDOW_S)
    old_abort = stale_signer.sign(command_message(CommandKind.ABORT, "old"), key)
    async with Bus.open(BusConfig(listen=[ep(ports[0])], connect=[ep(companion_port)])) as bus:
        await wait_for_token(bus, 1)
        bus.put(key, encode(start))
        await wait_until_async("the genuine start obeyed", obeyed, 10)
    async with Bus.open(BusConfig(listen=[ep(ports[1])], connect=[ep(companion_port)])) as bus:
        await wait_for_token(bus, 1)
        for _ in range(3):
            bus.put(key, encode(start))
            bus.put(key, encode(old_abort))
            await asyncio.sleep(0.2)
        await asyncio.sleep(0.5)


def test_only_the_ground_station_key_commands_the_drone(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int]
) -> None:
    make_plan(tmp_path, launch_m=[(10.0, -15.0)], width_m=300.0, height_m=120.0,
              mission_id=MISSION)
    gs = gs_signer(tmp_path)
    swarm = Swarm(tmp_path, tmp_path / "plan", [Drone(1, "px4", stub_args=QUICK_BOOT)],
                  speedup=SPEEDUP)
    port = unused_tcp_port_factory
    try:
        swarm.start_stubs()
        swarm.start_companions()
        swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol", timeout_s=120.0)
        acks = asyncio.run(outsider_attacks(port(), swarm.zenoh_ports[1]))
        asyncio.run(replays(gs, (port(), port()), swarm.zenoh_ports[1],
                            lambda: len(commands(swarm)) == 1))
        time.sleep(2.0)
        assert acks == 0  # the outsider's offers were not even answered
        assert patrolling(swarm), swarm.phase(1)
        assert [c for c in commands(swarm) if not c.startswith("start at")] == []
        assert len(commands(swarm)) == 1  # the genuine start, once (its replay refused)
        assert "return" not in swarm.phases(1) and "land" not in swarm.phases(1)

        async def genuine_return() -> None:
            config = BusConfig(listen=[ep(port())], connect=[ep(swarm.zenoh_ports[1])])
            async with Bus.open(config) as bus:
                report = await send_command(bus, KEYS, command_message(CommandKind.RETURN, "gs"),
                                            signer=gs, drones=[1], expect=[1])
                assert report.seen == [1]

        asyncio.run(genuine_return())
        assert swarm.companion_exit(1) == 0  # home and landed
    finally:
        swarm.group.stop_all()
    assert "return" in swarm.phases(1) and swarm.phases(1)[-1] == "landed"
    obeyed = [c for c in commands(swarm) if not c.startswith("start at")]
    assert obeyed and set(obeyed) == {"return: gs"}, obeyed
    (end,) = [r for r in swarm.flight_log(1) if r.get("kind") == "end"]
    drops = end["comms_drops"]
    assert drops["unsigned"] >= 2 * 4 and drops["bad_signature"] >= 2 * 4, drops
    assert drops["replayed"] >= 1 and drops["outside_window"] >= 1, drops



async def test_a_waiting_drone_given_the_key_ignores_an_outsiders_offer_and_takes_the_genuine(
    tmp_path: Path,
    unused_tcp_port_factory: Callable[[], int],
    unused_udp_port_factory: Callable[[], int],
) -> None:
    from groundstation.distribute import DeliveryStatus, distribute
    from swarmcore.auth import PUBLIC_KEY_FILE
    from tests.integration.distribution.helpers import Companion

    gs, intruder = gs_signer(tmp_path), memory_signer()
    plan = keyed(synthetic_plan(1, mission=MISSION), tmp_path)
    gs_port = unused_tcp_port_factory()
    drone = await Companion.start(1, tmp_path, listen=unused_tcp_port_factory(),
                                  udp=unused_udp_port_factory(), connect=[gs_port],
                                  extra=["--gs-key", str(tmp_path / "keys" / PUBLIC_KEY_FILE)])
    try:
        async with Bus.open(BusConfig(listen=[ep(gs_port)])) as bus:
            forged = await distribute(bus, plan, signer=intruder, auth=gs_auth(tmp_path, plan),
                                      timeout_s=3, resend_s=0.3)
            assert forged.timed_out and forged.deliveries[1].status is DeliveryStatus.OFFERED
            assert not drone.cache.exists()
            genuine = await distribute(bus, plan, signer=gs, auth=gs_auth(tmp_path, plan),
                                       timeout_s=20, resend_s=0.3)
        assert genuine.ok, genuine.deliveries
        assert "refused a plan offer" in drone.text() and "bad_signature" in drone.text()
    finally:
        await drone.stop()
