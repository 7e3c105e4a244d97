"""The stub vehicle process: the MAVLink transports, the scaled clock and `VehicleCore`, wired.

`run_stub` runs until `stop` is set (the CLI sets it on SIGINT/SIGTERM). The tasks share one
`VehicleCore` on one event loop (no locks needed): a receiver per link answers each message on
the link it came by (further links, `extra_links`, are a ground station's, as PX4's and
ArduPilot's extra MAVLink ports; every link gets the same telemetry, a simplification: ArduPilot
streams per port what was asked on it); the ticker advances the simulation and sends the streams
that fall due, sleeping until the next one (at most 50 ms of wall time), and writes the truth log
at `truth_rate_hz` of simulated time.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass
from pathlib import Path

from sim_vehicle_stub.truth import TruthLog
from sim_vehicle_stub.vehicle import StubConfig, VehicleCore
from swarmcore.clock import ScaledClock
from swarmcore.linkspec import LinkSpec
from swarmcore.mavlink import MAVLinkMessage, MavlinkTransport, SigningConfig

_log = logging.getLogger(__name__)
MAX_TICK_WALL_S = 0.05
MIN_TICK_WALL_S = 0.001


@dataclass(frozen=True, slots=True)
class RunOptions:
    link: LinkSpec
    speedup: float = 1.0
    signing_key: bytes | None = None
    truth_log: Path | None = None
    truth_rate_hz: float = 10.0
    extra_links: tuple[LinkSpec, ...] = ()


async def run_stub(config: StubConfig, options: RunOptions, stop: asyncio.Event) -> VehicleCore:
    """Fly one stub vehicle until `stop` is set; returns the core (for its counters)."""
    clock = ScaledClock(options.speedup)
    core = VehicleCore(config, now_s=clock.now_s())
    signing = None
    if options.signing_key is not None:
        signing = SigningConfig(
            key=options.signing_key, require_signed=True,
            allow_unsigned=core.personality.unsigned_allowed,
        )
    transports = [
        MavlinkTransport(spec, system_id=config.system_id, component_id=config.component_id,
                         signing=signing)
        for spec in (options.link, *options.extra_links)
    ]
    for opened, link in enumerate(transports):
        try:
            await link.open()  # before the truth log: a link that fails leaves no file behind
        except BaseException:
            for other in transports[:opened]:
                await other.close()
            raise
    transport = transports[0]
    truth = TruthLog(options.truth_log) if options.truth_log is not None else None
    _log.info(
        "sysid %d %s on %s (local %s), home %s, speed-up %g%s", config.system_id,
        config.autopilot, options.link, transport.local_address, config.home, options.speedup,
        ", signing" if signing else "",
    )

    def broadcast(messages: list[MAVLinkMessage]) -> None:
        for message in messages:
            for link in transports:
                link.send(message)

    async def receive(link: MavlinkTransport) -> None:
        async for rx in link:
            now_s = clock.now_s()
            broadcast(core.step(now_s))
            for reply in core.handle(rx.msg, now_s):
                link.send(reply, peer=rx.peer)

    timing = _TickTiming()

    async def tick() -> None:
        truth_period_s = 1.0 / options.truth_rate_hz
        next_truth_s = clock.now_s()
        planned_wall_s = time.monotonic()
        while not stop.is_set():
            timing.record(time.monotonic() - planned_wall_s)
            now_s = clock.now_s()
            broadcast(core.step(now_s))
            broadcast(core.telemetry_due(now_s))
            if truth is not None and now_s >= next_truth_s:
                truth.write(core.truth(now_s))
                next_truth_s = max(next_truth_s + truth_period_s, now_s)
            wake_s = min(core.next_due_s(), next_truth_s if truth is not None else now_s + 1.0)
            wall_s = (wake_s - clock.now_s()) / options.speedup
            sleep_s = min(MAX_TICK_WALL_S, max(MIN_TICK_WALL_S, wall_s))
            planned_wall_s = time.monotonic() + sleep_s
            await asyncio.sleep(sleep_s)

    wall_start_s = time.monotonic()
    sim_start_s = clock.now_s()
    try:
        async with asyncio.TaskGroup() as group:
            for link in transports:
                group.create_task(receive(link))
            ticker = group.create_task(tick())
            await stop.wait()
            ticker.cancel()
            for link in transports:
                await link.close()
    finally:
        for link in transports:
            await link.close()
        if truth is not None:
            truth.write(core.truth(clock.now_s()))
            truth.close()
        stats = transport.stats
        _log.info(
            "stopped: rx %d frames, %d bad (crc %d, signature %d, garbage %d, other %d, "
            "unknown id %d; replayed %d of the signature ones), %d for another system, "
            "%d setpoints refused",
            stats.frames_rx, stats.bad_frames, stats.bad_crc, stats.bad_signature,
            stats.bad_prefix, stats.bad_other, stats.unknown_msgid, stats.replayed,
            core.counters.wrong_target, core.counters.setpoints_refused,
        )
        wall_s = max(1e-9, time.monotonic() - wall_start_s)
        c = core.counters
        due = c.telemetry_sent + c.telemetry_skipped
        _log.info(
            "timing: rtf %.2f over %.1f s wall; telemetry sent %d of %d due (%.1f%%); "
            "%d ticks, lateness mean %.1f ms, max %.1f ms",
            (clock.now_s() - sim_start_s) / wall_s, wall_s, c.telemetry_sent, due,
            100.0 * c.telemetry_sent / due if due else 100.0, timing.ticks,
            1000.0 * timing.mean_late_s, 1000.0 * timing.max_late_s,
        )
    return core


class _TickTiming:
    """How late the ticker woke up compared with when it meant to (wall seconds)."""

    def __init__(self) -> None:
        self.ticks = 0
        self.total_late_s = 0.0
        self.max_late_s = 0.0

    def record(self, late_s: float) -> None:
        self.ticks += 1
        late_s = max(0.0, late_s)
        self.total_late_s += late_s
        self.max_late_s = max(self.max_late_s, late_s)

    @property
    def mean_late_s(self) -> float:
        return self.total_late_s / self.ticks if self.ticks else 0.0
