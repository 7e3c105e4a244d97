"""The drones' answers to late joiners over TLS with the swarm's access control (zenoh 1.10
checks queryable declarations, queries and replies like the rest): the ground station's query
reaches drone 1's queryable and its answer comes back, on tls/127.0.0.1."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from groundstation.certs import NodeFiles, make_ca, make_node_cert
from swarmcore.bus import Bus, BusConfig, BusSample, SwarmAccess
from swarmcore.wire import Channel, Keys

pytestmark = pytest.mark.integration
KEYS = Keys("tlsknown")
ACCESS = SwarmAccess(mission_id=KEYS.mission, drone_ids=[1, 2])


def secure(files: NodeFiles, listen: int, connect: tuple[int, ...] = ()) -> BusConfig:
    return BusConfig(listen=[f"tls/127.0.0.1:{listen}"],
                     connect=[f"tls/127.0.0.1:{p}" for p in connect], tls=files.tls(),
                     access_control=ACCESS)


async def test_a_query_and_its_answer_pass_the_access_control(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    make_ca(tmp_path)
    files = {n: make_node_cert(tmp_path, n) for n in ("gs", "drone1")}
    p1, p_gs = unused_tcp_port_factory(), unused_tcp_port_factory()
    key = KEYS.drone(1, Channel.KNOWN)
    async with Bus.open(secure(files["drone1"], p1)) as one, \
            Bus.open(secure(files["gs"], p_gs, (p1,))) as gs:
        queries = one.declare_queryable(key)

        async def serve() -> None:
            async for query in queries:
                query.reply(key, b"answer " + (query.parameter("nonce") or "").encode(),
                            attachment=b"tag")
                query.finish()

        server = asyncio.create_task(serve())
        try:
            answers: list[BusSample] = []
            deadline = time.monotonic() + 10.0  # the queryable reaches gs asynchronously
            while not answers and time.monotonic() < deadline:
                answers = await gs.get(f"{KEYS.all_drones(Channel.KNOWN)}?nonce=ab12",
                                       timeout_s=0.5)
                if not answers:
                    await asyncio.sleep(0.1)
        finally:
            queries.close()
            server.cancel()
    assert [(a.key, a.payload, a.attachment) for a in answers] == [(key, b"answer ab12", b"tag")]
