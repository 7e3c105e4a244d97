"""The bus façade over real zenoh sessions in one process (loopback, multicast off)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

import pytest

from swarmcore.bus import Bus, BusConfig, BusError, QueueMode
from tests.support.comms import ep
from tests.support.waits import wait_until_async

pytestmark = pytest.mark.integration


async def _connected(a: Bus, b: Bus) -> None:
    await wait_until_async("the sessions to connect", lambda: bool(a.peers() and b.peers()), 10.0)


async def test_default_config_opens_a_loopback_session() -> None:
    async with Bus.open() as bus:
        assert bus.zid and bus.peers() == []
        bus.put("sar/x/drone/1/state", b"nobody listens")


async def test_fifo_keeps_order_latest_keeps_the_newest_per_key(
    unused_tcp_port_factory: Callable[[], int],
) -> None:
    p1, p2 = unused_tcp_port_factory(), unused_tcp_port_factory()
    async with (
        Bus.open(BusConfig(listen=[ep(p1)])) as rx,
        Bus.open(BusConfig(listen=[ep(p2)], connect=[ep(p1)])) as tx,
    ):
        fifo = rx.subscribe("t/fifo", QueueMode.FIFO, maxsize=1000)
        latest = rx.subscribe("t/latest/*", QueueMode.LATEST, maxsize=10)
        await _connected(rx, tx)
        # a subscriber's declaration reaches the other side asynchronously: probe until it does
        deadline = time.monotonic() + 10.0
        while fifo.received == 0:
            assert time.monotonic() < deadline
            tx.put("t/fifo", b"probe")
            await asyncio.sleep(0.05)
        while fifo.get_nowait() is not None:
            pass
        for i in range(200):
            tx.put("t/fifo", str(i).encode())
        got = []
        while len(got) < 200:
            sample = await asyncio.wait_for(fifo.get(), 5.0)
            assert sample is not None
            if sample.payload != b"probe":
                got.append(int(sample.payload))
        assert got == list(range(200))

        for i in range(50):
            tx.put("t/latest/a", f"a{i}".encode())
            tx.put("t/latest/b", f"b{i}".encode())
        await wait_until_async("100 samples on t/latest/*", lambda: latest.received >= 100, 5.0)
        values = {s.key: s.payload for s in iter(latest.get_nowait, None)}
        assert values == {"t/latest/a": b"a49", "t/latest/b": b"b49"}


async def test_closing_under_traffic_is_clean(unused_tcp_port_factory: Callable[[], int]) -> None:
    p1, p2 = unused_tcp_port_factory(), unused_tcp_port_factory()
    async with Bus.open(BusConfig(listen=[ep(p2)], connect=[ep(p1)])) as tx:
        rx = await Bus.connect(BusConfig(listen=[ep(p1)]))
        sub = rx.subscribe("t/**", QueueMode.FIFO, maxsize=16)
        alive = rx.subscribe_liveliness("t/alive/*")
        tx.declare_token("t/alive/1")
        await _connected(rx, tx)
        change = await asyncio.wait_for(alive.get(), 10.0)
        assert change is not None and change.alive and change.key == "t/alive/1"

        async def flood() -> None:
            for i in range(2000):
                tx.put("t/x", str(i).encode())
                if i % 50 == 0:
                    await asyncio.sleep(0)

        flooding = asyncio.create_task(flood())
        await asyncio.sleep(0.05)
        await rx.aclose()  # subscribers undeclared first, then the session
        await flooding  # the publisher never noticed, nothing raised on either side
        assert sub.received > 0  # traffic was flowing when the session closed
        assert await sub.get() is None  # a closed subscription ends iteration at once
        assert [c async for c in alive] == []
        with pytest.raises(BusError):
            rx.put("t/x", b"after close")
        await rx.aclose()  # idempotent
