"""Waiting for a condition in a test: polling, bounded in time, failing the test with what was
awaited. One for plain code (processes, logs on disk) and one for asyncio code (the condition is
checked between the event loop's other work).

    wait_until("drone 2 in patrol", lambda: swarm.phase(2) == "patrol", 60.0, swarm.dead)
    await wait_until_async("drone 2's state", lambda: 2 in comms.peers(), 10.0)
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

import pytest


def _no_process() -> str | None:
    return None


def _still_waiting(what: str, timeout_s: float, deadline: float,
                   alive: Callable[[], str | None]) -> None:
    """Fail the test if the wait is over: past its deadline, or a process it needs has died."""
    if time.monotonic() > deadline:
        pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
    dead = alive()
    if dead is not None:
        pytest.fail(f"{dead} exited while waiting for {what}")


def wait_until(what: str, condition: Callable[[], bool], timeout_s: float = 90.0,
               alive: Callable[[], str | None] = _no_process, poll_s: float = 0.2) -> None:
    """Poll `condition` every `poll_s` until it holds (fail after `timeout_s`, or as soon as
    `alive()` names a process that died)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        _still_waiting(what, timeout_s, deadline, alive)
        time.sleep(poll_s)


async def wait_until_async(what: str, condition: Callable[[], bool], timeout_s: float,
                           alive: Callable[[], str | None] = _no_process,
                           poll_s: float = 0.05) -> None:
    """Poll `condition` every `poll_s` on the running event loop until it holds (fail after
    `timeout_s`, or as soon as `alive()` names a process that died)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        _still_waiting(what, timeout_s, deadline, alive)
        await asyncio.sleep(poll_s)
