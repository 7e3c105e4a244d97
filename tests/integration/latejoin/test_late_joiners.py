"""Late joiners get the mission's state (issue 14): real zenoh sessions on loopback, multicast
off. A monitor started after the identification shows the target from the drones' answers; a
drone killed after the confirmation and restarted learns the target from its teammate and does
not announce it again as new; forged and untagged answers are dropped and counted."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import sys
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from companion.comms import DroneComms
from groundstation.monitor import SwarmView, watch
from swarmcore.bus import Bus, BusConfig, BusQuery, Subscription
from swarmcore.clock import ScaledClock
from swarmcore.nodeauth import ground_station_auth
from swarmcore.wire import (
    AlertKind,
    Channel,
    Keys,
    KnownState,
    KnownTarget,
    MissionStart,
    TargetAlert,
    encode,
    make_target_id,
)
from tests.integration.latejoin.drone_proc import SEEN_FROM_TICK, TICK_S
from tests.support.comms import ep, running
from tests.support.keys import drone_auth
from tests.support.states import drone_state, target_alert
from tests.support.waits import wait_until_async

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[3]
MISSION = "late"
KEYS = Keys(MISSION)
NODES = [1, 2, 3]
T1 = make_target_id(1, 1)


@contextlib.asynccontextmanager
async def drone(work: Path, drone_id: int, listen: str,
                connect: list[str] | None = None) -> AsyncIterator[DroneComms]:
    """Drone `drone_id`'s comms on a session of this process, publishing its state at 20 Hz."""
    async with Bus.open(BusConfig(listen=[listen], connect=connect or [])) as bus:
        comms = DroneComms(bus, KEYS, drone_id, ScaledClock(), state_rate_hz=20.0,
                           auth=drone_auth(work, MISSION, drone_id, NODES))
        async with running(comms, drone_state(drone_id, 10.0 * drone_id, 5.0)):
            yield comms


class DroneProcess:
    """tests/integration/latejoin/drone_proc.py (drone 1) as a child process."""

    def __init__(self, proc: asyncio.subprocess.Process) -> None:
        self.proc = proc

    async def line(self, prefix: str, timeout_s: float = 20.0) -> str:
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            raw = await asyncio.wait_for(self.proc.stdout.readline(), remaining)
            if not raw:
                raise AssertionError(f"drone 1 exited (rc {self.proc.returncode}) before "
                                     f"{prefix!r}")
            text = raw.decode().strip()
            if text.split(" ", 1)[0] == prefix:
                return text[len(prefix):].strip()
        raise AssertionError(f"drone 1 printed no {prefix!r} line in {timeout_s} s")

    async def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command.encode() + b"\n")
        await self.proc.stdin.drain()


@contextlib.asynccontextmanager
async def drone_process(work: Path, listen: str, connect: str,
                        *extra: str) -> AsyncIterator[DroneProcess]:
    drone_auth(work, MISSION, 1, NODES)  # its key, made before it starts
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "tests.integration.latejoin.drone_proc", "--mission", MISSION,
        "--listen", listen, "--connect", connect, "--work", str(work), *extra,
        cwd=ROOT, stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    child = DroneProcess(proc)
    try:
        await child.line("ready", timeout_s=30.0)
        yield child
    finally:
        if proc.returncode is None:
            proc.kill()
        await proc.wait()


def collect(comms: DroneComms, into: list[TargetAlert]) -> Callable[[], list[TargetAlert]]:
    def drained() -> list[TargetAlert]:
        into.extend(comms.drain_alerts())
        return into
    return drained


async def test_a_monitor_started_after_the_identification_shows_the_target(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    p1, p2, p_gs = (unused_tcp_port_factory() for _ in range(3))
    async with drone(tmp_path, 1, ep(p1)) as one, drone(tmp_path, 2, ep(p2), [ep(p1)]) as two:
        await wait_until_async("drones 1 and 2 see each other",
                               lambda: 2 in one.peers() and 1 in two.peers(), 10.0)
        two.dispatch(MissionStart(sender=0, seq=1, t_s=0.0, start_unix_s=1_790_000_000.0))
        for kind in (AlertKind.SUSPECTED, AlertKind.CONFIRMED, AlertKind.IDENTIFIED):
            one.publish_alert(target_alert(1, kind, T1, 30.0, 8.0, ring_radius_m=15.0
                                           if kind is AlertKind.CONFIRMED else None))
        received: list[TargetAlert] = []
        await wait_until_async("drone 2 has the three alerts",
                               lambda: len(collect(two, received)()) == 3, 5.0)

        # the monitor starts now: every alert was sent before it existed
        gs = ground_station_auth(tmp_path / "keys", MISSION, NODES)
        view = SwarmView()
        async with Bus.open(BusConfig(listen=[ep(p_gs)], connect=[ep(p1), ep(p2)])) as bus:
            started = time.monotonic()
            task = asyncio.create_task(watch(bus, KEYS, duration_s=None, interval_s=0.1,
                                             view=view, auth=gs))
            try:
                await wait_until_async(
                    "the monitor to show T001-0001 identified",
                    lambda: T1 in view.targets and view.targets[T1].status is AlertKind.IDENTIFIED,
                    10.0)
                shown_after_s = time.monotonic() - started
                await wait_until_async("both drones answered", lambda: view.known_answers >= 2,
                                       5.0)
            finally:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
    target = view.targets[T1]
    assert (target.x_m, target.y_m, target.detector) == (30.0, 8.0, 1)
    assert target.reporters == {1}  # drone 1's alerts, as both drones' answers say
    # all of it from the answers (the alerts were sent before the monitor existed): one report
    assert view.drones[1].alerts == 1
    assert {1, 2} <= set(view.drones)
    assert view.drones[2].started_unix_s == 1_790_000_000.0
    assert not view.refused_answers
    print(f"late monitor: target shown {shown_after_s:.2f} s after it started")
    assert shown_after_s < 3.0


async def _serve_forged(bus: Bus, work: Path) -> Subscription[BusQuery]:
    """An intruder's queryables: drone 3's key answering untagged, and drone 1's key answered
    with drone 3's tags (drone 3 cannot make drone 1's)."""
    three = drone_auth(work, MISSION, 3, NODES)
    fake = KnownTarget(target_id=make_target_id(3, 7), kind=AlertKind.IDENTIFIED, x_m=1.0,
                       y_m=2.0, confidence=1.0, detector=3, reporter=3)
    queries = bus.declare_queryable(KEYS.all_drones(Channel.KNOWN))

    async def serve() -> None:
        async for query in queries:
            nonce = query.parameter("nonce") or ""
            for sender, tagged in ((3, False), (1, True)):
                key = KEYS.drone(sender, Channel.KNOWN)
                payload = encode(KnownState(sender=sender, seq=int(time.time() * 1e6),
                                            t_s=0.0, nonce=nonce, targets=[fake]))
                query.reply(key, payload, attachment=three.tag(key, payload) if tagged else None)
            query.finish()

    asyncio.get_running_loop().create_task(serve())
    return queries


async def test_forged_and_untagged_answers_are_dropped_and_counted(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    p1, p2, p_gs = (unused_tcp_port_factory() for _ in range(3))
    fake_id = make_target_id(3, 7)
    async with drone(tmp_path, 2, ep(p1)) as two, \
            Bus.open(BusConfig(listen=[ep(p2)], connect=[ep(p1)])) as intruder:
        queries = await _serve_forged(intruder, tmp_path)
        try:
            # drone 2 asking every drone gets the two forged answers only (asked again while
            # the intruder's queryable is not known to drone 2's session yet)
            accepted = 0
            for _ in range(20):
                accepted += await two.ask_known(None, timeout_s=0.5)
                if two.teammate_refusals:
                    break
            assert accepted == 0 and fake_id not in two.known_targets
            assert two.teammate_refusals == {"unsigned": 1, "bad_signature": 1}
            assert not two.drain_alerts()
            # and so does a monitor
            gs = ground_station_auth(tmp_path / "keys", MISSION, NODES)
            view = SwarmView()
            async with Bus.open(BusConfig(listen=[ep(p_gs)], connect=[ep(p1), ep(p2)])) as bus:
                task = asyncio.create_task(watch(bus, KEYS, duration_s=None, interval_s=0.1,
                                                 view=view, auth=gs))
                try:
                    await wait_until_async(
                        "the monitor to refuse both forged answers and take drone 2's",
                        lambda: view.refused_answers["unsigned"] >= 1
                        and view.refused_answers["bad_signature"] >= 1
                        and view.known_answers >= 1, 10.0)
                finally:
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await task
        finally:
            queries.close()
    assert fake_id not in view.targets
    assert set(view.refused_answers) == {"unsigned", "bad_signature"}


@pytest.mark.slow
async def test_a_drone_killed_after_the_confirmation_and_restarted_does_not_announce_it_again(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    p1, p2 = unused_tcp_port_factory(), unused_tcp_port_factory()
    async with drone(tmp_path, 2, ep(p2)) as two:
        received: list[TargetAlert] = []
        alerts = collect(two, received)
        async with drone_process(tmp_path, ep(p1), ep(p2)) as first_life:
            await wait_until_async("drone 1", lambda: 1 in two.peers(), 10.0)
            await first_life.send("found")
            await wait_until_async("drone 1's CONFIRMED", lambda: any(
                a.kind is AlertKind.CONFIRMED for a in alerts()), 5.0)
            first_life.proc.kill()  # SIGKILL after the confirmation
            await first_life.proc.wait()
        await wait_until_async("drone 1 gone", lambda: 1 not in two.alive_peers, 5.0)
        assert two.known_targets[T1].kind is AlertKind.CONFIRMED
        before = len(alerts())

        async with drone_process(tmp_path, ep(p1), ep(p2), "--fly-over") as second_life:
            done = json.loads(await second_life.line("done", timeout_s=20.0))
            await wait_until_async("drone 1 back", lambda: 1 in two.peers(), 5.0)
        after_restart = alerts()[before:]

    # the restarted drone learned the target from drone 2's answer, tagged and checked ...
    assert [T1, "confirmed", 2] in done["learned"]
    assert done["learned_tick"] < SEEN_FROM_TICK  # before the target came into view
    print(f"restarted drone 1 learned T001-0001 at tick {done['learned_tick']} "
          f"({done['learned_tick'] * TICK_S:.2f} s after its machine started)")
    assert T1 in done["known"]
    assert two.answered_queries >= 1
    # ... and, flying over it from 1 s after the restart on, announced nothing as new
    assert not [k for _, k in done["emitted"] if k == "suspected"], done
    assert not [a for a in after_restart if a.kind is AlertKind.SUSPECTED], after_restart
    # the same ticks without what it learned: a new SUSPECTED of the known survivor
    assert [T1, "suspected"] in done["control"], done
