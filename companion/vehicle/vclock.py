"""The vehicle's clock: time taken from the autopilot's own telemetry.

Every GLOBAL_POSITION_INT, ATTITUDE and SYSTEM_TIME carries `time_boot_ms`, the autopilot's time
since boot. Control and the mission run on this clock, so the companion follows a stub run K times
faster than real time (or SITL faster than real time) without being told K.

Between samples the clock interpolates with the observed rate (vehicle seconds per wall second,
estimated over a window of a few seconds; 1.0 until it has been measured). It never goes back:
if the vehicle reboots (time_boot_ms drops) the clock carries on from where it was, re-anchored.
Before the first sample it runs at wall-clock rate from 0; the first sample moves it forward to
the vehicle's time, or, if the vehicle booted later than this clock started, offsets the vehicle's
time so that the clock carries on without a jump back.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from collections.abc import Callable

logger = logging.getLogger(__name__)


class VehicleClock:
    """A `swarmcore.clock.Clock` driven by the vehicle's `time_boot_ms`."""

    def __init__(
        self,
        wall_s: Callable[[], float] = time.monotonic,
        *,
        rate_window_s: float = 5.0,
        min_rate_span_s: float = 1.0,
        max_sleep_slice_s: float = 0.25,
    ) -> None:
        self._wall_s = wall_s
        self._rate_window_s = rate_window_s
        self._min_rate_span_s = min_rate_span_s
        self._max_sleep_slice_s = max_sleep_slice_s
        self._samples: deque[tuple[float, float]] = deque()  # (wall_s, vehicle_s)
        self._anchor_wall_s = wall_s()
        self._anchor_vehicle_s = 0.0
        self._offset_s = 0.0  # added to the vehicle's boot time after a reboot
        self._last_boot_s: float | None = None
        self._last_returned_s = 0.0
        self.rate = 1.0
        self.samples_seen = 0
        self.reboots_seen = 0

    @property
    def rate_known(self) -> bool:
        """True once the vehicle's time has been followed over `min_rate_span_s` of wall time, so
        that `rate` (and with it every sleep on this clock) is measured, not assumed."""
        return len(self._samples) >= 2 and (
            self._samples[-1][0] - self._samples[0][0] >= self._min_rate_span_s
        )

    @property
    def synced(self) -> bool:
        """True once the vehicle has reported its time at least once."""
        return self.samples_seen > 0

    def observe_boot_ms(self, time_boot_ms: int) -> None:
        """Feed `time_boot_ms` of a telemetry message as it arrives."""
        boot_s = time_boot_ms / 1000.0
        if not math.isfinite(boot_s) or boot_s < 0.0:
            return
        wall = self._wall_s()
        if self._last_boot_s is not None and boot_s < self._last_boot_s - 1.0:
            # The vehicle rebooted: keep this clock monotonic.
            self.reboots_seen += 1
            logger.warning(
                "vehicle time went back (%.3f s -> %.3f s): vehicle rebooted?",
                self._last_boot_s,
                boot_s,
            )
            self._offset_s = self.now_s() - boot_s
            self._samples.clear()
        elif self._last_boot_s is not None and boot_s < self._last_boot_s:
            return  # reordered datagram: ignore
        elif self._last_boot_s is None and boot_s < self.now_s():
            # The first sample, from a vehicle that booted after this clock started: carry on
            # from here rather than freeze until the vehicle catches up.
            self._offset_s = self.now_s() - boot_s
        self._last_boot_s = boot_s
        vehicle_s = boot_s + self._offset_s
        self.samples_seen += 1
        self._samples.append((wall, vehicle_s))
        while self._samples and wall - self._samples[0][0] > self._rate_window_s:
            self._samples.popleft()
        first_wall, first_vehicle = self._samples[0]
        span_wall = wall - first_wall
        if span_wall >= self._min_rate_span_s:
            rate = (vehicle_s - first_vehicle) / span_wall
            if math.isfinite(rate) and rate > 0.0:
                self.rate = rate
        self._anchor_wall_s = wall
        self._anchor_vehicle_s = vehicle_s

    def now_s(self) -> float:
        """Vehicle seconds (since its boot, plus any reboot offset); monotonic."""
        estimate = self._anchor_vehicle_s + (self._wall_s() - self._anchor_wall_s) * self.rate
        if estimate < self._last_returned_s:
            estimate = self._last_returned_s
        self._last_returned_s = estimate
        return estimate

    def time_boot_ms(self) -> int:
        """The current vehicle time as a MAVLink time_boot_ms field."""
        return int(self.now_s() * 1000.0) & 0xFFFFFFFF

    async def sleep(self, duration_s: float) -> None:
        """Wait `duration_s` of vehicle time (in wall slices, re-reading the rate each time)."""
        target_s = self.now_s() + max(0.0, duration_s)
        while True:
            remaining_s = target_s - self.now_s()
            if remaining_s <= 0.0:
                return
            await asyncio.sleep(min(remaining_s / self.rate, self._max_sleep_slice_s))
