"""zenoh's TLS with mutual authentication and its access control, over real sessions on loopback
(tls/127.0.0.1, multicast off) with certificates made here by `groundstation.certs`.

- A peer without a certificate of the swarm's CA (none at all, or one of another CA) is refused
  in the handshake: it has no peers and nothing it puts reaches the swarm.
- A drone's certificate may put and declare liveliness only under its own keys: drone 2 putting
  drone 1's state, or a mission command, is dropped by the receiver's access control (the
  sender here has no rules of its own, as an intruder's would not), while its own state and the
  ground station's command get through.

Each negative check follows a positive control over the same link: a message sent after the
refused one arrives (one link delivers in order), then a short bounded wait.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

import pytest

from groundstation.certs import NodeFiles, make_ca, make_node_cert
from swarmcore.bus import Bus, BusConfig, BusSample, QueueMode, Subscription, SwarmAccess
from swarmcore.wire import Channel, Keys
from tests.support.waits import wait_until_async

pytestmark = pytest.mark.integration

KEYS = Keys("tlstest")
ACCESS = SwarmAccess(mission_id=KEYS.mission, drone_ids=[1, 2])
SETTLE_S = 0.3
"""How long a refused message is given to show up after the control message that followed it."""


def tls_ep(port: int) -> str:
    return f"tls/127.0.0.1:{port}"


@pytest.fixture(scope="module")
def swarm(tmp_path_factory: pytest.TempPathFactory) -> dict[str, NodeFiles]:
    """The swarm's CA and the certificates of gs, drone1, drone2."""
    cert_dir = tmp_path_factory.mktemp("tls")
    make_ca(cert_dir)
    return {node: make_node_cert(cert_dir, node) for node in ("gs", "drone1", "drone2")}


@pytest.fixture(scope="module")
def outsider(tmp_path_factory: pytest.TempPathFactory) -> NodeFiles:
    """A `drone1` certificate of another CA: the right name, the wrong signer."""
    cert_dir = tmp_path_factory.mktemp("other-ca")
    make_ca(cert_dir)
    return make_node_cert(cert_dir, "drone1")


def secure(files: NodeFiles, *, listen: int | None = None, connect: tuple[int, ...] = (),
           access: SwarmAccess | None = ACCESS) -> BusConfig:
    """A node of the swarm: TLS with its certificate, the swarm's access control (or none)."""
    return BusConfig(listen=[tls_ep(listen)] if listen is not None else [],
                     connect=[tls_ep(p) for p in connect], tls=files.tls(), access_control=access)


class Received:
    """Everything a subscription got, kept for the checks."""

    def __init__(self, sub: Subscription[BusSample]) -> None:
        self.sub = sub
        self.samples: list[BusSample] = []

    def drain(self) -> list[BusSample]:
        self.samples.extend(iter(self.sub.get_nowait, None))
        return self.samples

    def payloads(self, key: str | None = None) -> list[bytes]:
        return [s.payload for s in self.drain() if key is None or s.key == key]

    async def deliver(self, tx: Bus, key: str, payload: bytes, timeout_s: float = 10.0) -> None:
        """Put `payload` on `key` from `tx` until it is here (a subscription reaches the sender
        asynchronously: the first puts may go nowhere)."""
        deadline = time.monotonic() + timeout_s
        while True:
            tx.put(key, payload)
            try:
                while (sample := await asyncio.wait_for(self.sub.get(), 0.1)) is not None:
                    self.samples.append(sample)
                    if sample.key == key and sample.payload == payload:
                        return
            except TimeoutError:
                pass
            assert time.monotonic() < deadline, f"{payload!r} on {key} never arrived"


@pytest.mark.parametrize("who", ["no certificate", "another CA's certificate"])
async def test_a_peer_without_a_valid_certificate_cannot_join(
    who: str, swarm: dict[str, NodeFiles], outsider: NodeFiles,
    unused_tcp_port_factory: Callable[[], int],
) -> None:
    port = unused_tcp_port_factory()
    if who == "no certificate":  # trusts the swarm's CA (so it could check the server), no own
        intruder = BusConfig(listen=[], connect=[tls_ep(port)], extra={"transport/link/tls": {
            "root_ca_certificate": str(swarm["gs"].ca_certificate)}})
    else:  # its own CA's certificate, the swarm's CA to check the server with
        files = NodeFiles(swarm["gs"].ca_certificate, outsider.certificate, outsider.private_key)
        intruder = BusConfig(listen=[], connect=[tls_ep(port)], tls=files.tls())
    async with Bus.open(secure(swarm["gs"], listen=port)) as gs:
        got = Received(gs.subscribe(f"{KEYS.root}/**", QueueMode.FIFO))
        async with Bus.open(secure(swarm["drone1"], connect=(port,))) as drone:
            await got.deliver(drone, KEYS.drone(1, Channel.STATE), b"member")
        async with Bus.open(intruder) as bad:
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                bad.put(KEYS.drone(1, Channel.STATE), b"intruder")
                assert bad.peers() == []
                await asyncio.sleep(0.05)
            assert bad.peers() == [] and gs.peers() == []
        assert b"intruder" not in got.payloads()


async def test_a_drone_cannot_publish_or_be_alive_under_another_drones_keys(
    swarm: dict[str, NodeFiles], unused_tcp_port_factory: Callable[[], int],
) -> None:
    port = unused_tcp_port_factory()
    async with Bus.open(secure(swarm["gs"], listen=port)) as gs:
        states = Received(gs.subscribe(KEYS.all_drones(Channel.STATE), QueueMode.FIFO))
        alive = gs.subscribe_liveliness(KEYS.all_alive)
        # drone 2's certificate in a session with no rules of its own: the receiver refuses
        async with Bus.open(secure(swarm["drone2"], connect=(port,), access=None)) as drone2:
            await states.deliver(drone2, KEYS.drone(2, Channel.STATE), b"own")
            drone2.declare_token(KEYS.alive(1))
            drone2.put(KEYS.drone(1, Channel.STATE), b"spoofed")
            drone2.declare_token(KEYS.alive(2))
            await states.deliver(drone2, KEYS.drone(2, Channel.STATE), b"after")
            await wait_until_async("drone 2's token", lambda: alive.received >= 1, 5.0)
            await asyncio.sleep(SETTLE_S)
            assert states.payloads(KEYS.drone(1, Channel.STATE)) == []
            changes = list(iter(alive.get_nowait, None))
            assert [(c.key, c.alive) for c in changes] == [(KEYS.alive(2), True)]


async def test_only_the_ground_stations_certificate_may_command(
    swarm: dict[str, NodeFiles], unused_tcp_port_factory: Callable[[], int],
) -> None:
    port = unused_tcp_port_factory()
    async with Bus.open(secure(swarm["drone1"], listen=port)) as drone1:
        received = Received(drone1.subscribe(f"{KEYS.root}/**", QueueMode.FIFO))
        ground = drone1.subscribe_liveliness(KEYS.alive("gs"))
        async with (
            Bus.open(secure(swarm["drone2"], connect=(port,), access=None)) as drone2,
            Bus.open(secure(swarm["gs"], connect=(port,))) as gs,
        ):
            gs.declare_token(KEYS.alive("gs"))
            await received.deliver(drone2, KEYS.drone(2, Channel.STATE), b"probe")
            for key in (KEYS.broadcast_cmd, KEYS.drone(1, Channel.CMD),
                        KEYS.drone(1, Channel.PLAN)):
                drone2.put(key, b"forged")
            await received.deliver(drone2, KEYS.drone(2, Channel.STATE), b"after")
            await received.deliver(gs, KEYS.broadcast_cmd, b"genuine")
            gs.put(KEYS.drone(1, Channel.PLAN), b"genuine plan")
            await wait_until_async("the ground station's token", lambda: ground.received >= 1,
                                   5.0)
            await asyncio.sleep(SETTLE_S)
            assert b"forged" not in received.payloads()
            assert received.payloads(KEYS.drone(1, Channel.PLAN)) == [b"genuine plan"]


async def test_a_drone_waiting_for_any_missions_plan_gets_it(
    swarm: dict[str, NodeFiles], unused_tcp_port_factory: Callable[[], int],
) -> None:
    """A companion waiting for its first plan subscribes to sar/*/drone/N/plan: wider than the
    mission's keys, and still allowed (zenoh refuses a subscription wider than its rule)."""
    port = unused_tcp_port_factory()
    async with (
        Bus.open(secure(swarm["gs"], listen=port)) as gs,
        Bus.open(secure(swarm["drone1"], connect=(port,))) as drone1,
    ):
        plans = Received(drone1.subscribe("sar/*/drone/1/plan", QueueMode.FIFO))
        await plans.deliver(gs, KEYS.drone(1, Channel.PLAN), b"plan", timeout_s=5.0)

