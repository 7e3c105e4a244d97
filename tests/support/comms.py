"""Drones' comms over real zenoh sessions on loopback, for tests: endpoints, and a `DroneComms`
running (receiving, and publishing one state at its rate) for the length of a block.

    async with Bus.open(BusConfig(listen=[ep(port)])) as bus:
        comms = DroneComms(bus, keys, 1, ScaledClock(), state_rate_hz=20.0)
        async with running(comms, drone_state(1)):
            ...
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

from companion.comms import DroneComms
from swarmcore.wire import DroneState


def ep(port: int) -> str:
    """The zenoh endpoint tcp/127.0.0.1:PORT."""
    return f"tcp/127.0.0.1:{port}"


@contextlib.asynccontextmanager
async def running(comms: DroneComms, state: DroneState) -> AsyncIterator[DroneComms]:
    """`comms` receiving, and publishing `state` at its state rate, until the block ends."""
    tasks = [
        asyncio.create_task(comms.run()),
        asyncio.create_task(comms.run_state_publisher(lambda: state)),
    ]
    try:
        yield comms
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
