"""Clocks injected into everything that reads time.

Control, mission logic and the stub vehicle's physics take time from a `Clock`, never from
`time` directly, so that tests run in simulated time and the stub can run faster than real time.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    """A source of time in seconds, monotonic, with an awaitable sleep in the same time base."""

    def now_s(self) -> float:
        """Seconds since this clock's epoch."""
        ...

    async def sleep(self, duration_s: float) -> None:
        """Wait `duration_s` seconds of this clock's time."""
        ...


class ScaledClock:
    """Monotonic wall time run `speedup` times faster; `speedup=1` is real time."""

    def __init__(self, speedup: float = 1.0, start_s: float = 0.0) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = speedup
        self._start_s = start_s
        self._wall_epoch_s = time.monotonic()

    def now_s(self) -> float:
        return self._start_s + (time.monotonic() - self._wall_epoch_s) * self.speedup

    def wall_s(self, duration_s: float) -> float:
        """The wall-clock duration of `duration_s` seconds of this clock's time."""
        return duration_s / self.speedup

    async def sleep(self, duration_s: float) -> None:
        await asyncio.sleep(max(0.0, duration_s) / self.speedup)


class ManualClock:
    """A clock that moves only when told to: for unit tests and in-process simulation."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s

    def now_s(self) -> float:
        return self._now_s

    def advance(self, duration_s: float) -> None:
        if duration_s < 0.0:
            raise ValueError(f"a clock does not go back: {duration_s}")
        self._now_s += duration_s

    async def sleep(self, duration_s: float) -> None:
        self.advance(max(0.0, duration_s))
        await asyncio.sleep(0)
