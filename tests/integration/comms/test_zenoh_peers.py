"""Real zenoh sessions on loopback (multicast scouting off): a drone's comms in this process and
a teammate's in a separate process."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import signal
import sys
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from companion.comms import DroneComms, PeerEventKind
from swarmcore.bus import Bus, BusConfig
from swarmcore.clock import ScaledClock
from swarmcore.wire import (
    AlertKind,
    Channel,
    DropReason,
    Keys,
    Phase,
    TargetAlert,
    encode,
    make_target_id,
)
from tests.support.comms import ep, running
from tests.support.keys import drone_auth
from tests.support.states import drone_state, target_alert
from tests.support.waits import wait_until_async

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[3]
MISSION = "itest"
KEYS = Keys(MISSION)


class PeerProcess:
    """tests/integration/comms/peer_proc.py as a child process, driven over stdin/stdout."""

    def __init__(self, proc: asyncio.subprocess.Process) -> None:
        self.proc = proc
        self.alerts: list[dict[str, object]] = []

    async def line(self, prefix: str, timeout_s: float = 10.0) -> str:
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"peer printed no {prefix!r} line in {timeout_s} s")
            raw = await asyncio.wait_for(self.proc.stdout.readline(), remaining)
            if not raw:
                raise AssertionError(f"peer exited (rc {self.proc.returncode}) before {prefix!r}")
            text = raw.decode().strip()
            if text.startswith("alert "):
                self.alerts.append(json.loads(text[len("alert ") :]))
            if text.split(" ", 1)[0] == prefix:
                return text[len(prefix) :].strip()

    async def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command.encode() + b"\n")
        await self.proc.stdin.drain()

    async def report(self) -> dict[str, object]:
        await self.send("report")
        report: dict[str, object] = json.loads(await self.line("report"))
        return report


@contextlib.asynccontextmanager
async def peer_process(
    work: Path, drone_id: int, listen: str, connect: str, lease_ms: int | None = None
) -> AsyncIterator[PeerProcess]:
    lease = ["--lease-ms", str(lease_ms)] if lease_ms else []
    drone_auth(work, MISSION, drone_id, [1, 2, 3])  # its key, made before it starts
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "tests.integration.comms.peer_proc",
        "--id",
        str(drone_id),
        "--mission",
        MISSION,
        "--listen",
        listen,
        "--connect",
        connect,
        "--work",
        str(work),
        *lease,
        cwd=ROOT,
        stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    peer = PeerProcess(proc)
    try:
        await peer.line("ready", timeout_s=30.0)
        yield peer
    finally:
        if proc.returncode is None:
            proc.kill()
        await proc.wait()


@contextlib.asynccontextmanager
async def local_drone(
    work: Path, listen: str, drone_id: int = 1, stale_after_s: float = 1.0
) -> AsyncIterator[DroneComms]:
    """Drone `drone_id`'s comms on a session of this process, publishing its state at 20 Hz,
    tagged with its node key in `work`/keys."""
    clock = ScaledClock()
    async with Bus.open(BusConfig(listen=[listen])) as bus:
        comms = DroneComms(
            bus, KEYS, drone_id, clock, state_rate_hz=20.0, stale_after_s=stale_after_s,
            auth=drone_auth(work, MISSION, drone_id, [1, 2, 3]),
        )
        async with running(comms, drone_state(drone_id, battery=1.0)):
            yield comms


async def test_two_peers_see_each_other_and_exchange_alerts(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    port_1, port_2 = unused_tcp_port_factory(), unused_tcp_port_factory()
    async with local_drone(tmp_path, ep(port_1)) as me, \
            peer_process(tmp_path, 2, ep(port_2), ep(port_1)) as peer:
        await wait_until_async("drone 2's state", lambda: 2 in me.peers(), 10.0)
        first_seq = me.peers()[2].seq
        await wait_until_async("a stream of states (seqs: the sender's clock, us)",
                               lambda: me.peers()[2].seq > first_seq + 250_000, 5.0)
        assert 2 in me.alive_peers
        assert me.peers()[2].x_m == 20.0 and me.peers()[2].phase is Phase.PATROL
        report = await peer.report()
        assert "1" in report["peers"]  # type: ignore[operator]
        assert 1 in report["alive"]  # type: ignore[operator]

        # an alert from the other process reaches this one ...
        await peer.send("alert")
        received: list[TargetAlert] = []
        await wait_until_async(
            "alert", lambda: bool(received.extend(me.drain_alerts()) or received), 5.0
        )
        assert received[0].kind is AlertKind.CONFIRMED and received[0].detector == 2
        assert received[0].target_id == make_target_id(2, 1)
        # ... and one from this process reaches the other
        me.publish_alert(
            target_alert(1, AlertKind.IDENTIFIED, make_target_id(2, 1), 26.0, 72.0,
                         confidence=1.0, detector=2)
        )
        await peer.line("alert")
        assert peer.alerts[-1]["kind"] == "identified" and peer.alerts[-1]["sender"] == 1
        assert not me.drops


async def test_killed_peer_is_seen_vanishing_through_liveliness(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    port_1, port_2 = unused_tcp_port_factory(), unused_tcp_port_factory()
    async with (
        local_drone(tmp_path, ep(port_1), stale_after_s=5.0) as me,
        peer_process(tmp_path, 2, ep(port_2), ep(port_1)) as peer,
    ):
        await wait_until_async("drone 2", lambda: 2 in me.alive_peers and 2 in me.peers(), 10.0)
        me.drain_peer_events()
        peer.proc.kill()  # SIGKILL: no goodbye from its session
        killed_at = time.monotonic()
        await wait_until_async(
            "liveliness to report drone 2 gone", lambda: 2 not in me.alive_peers, 5.0
        )
        noticed_after_s = time.monotonic() - killed_at
        events = me.drain_peer_events()
        vanished = [e for e in events if e.kind is PeerEventKind.VANISHED]
        assert [e.drone_id for e in vanished] == [2]
        assert vanished[0].last_state is not None and vanished[0].last_state.sender == 2
        assert 2 not in me.peers()
        # far sooner than the 5 s staleness or the 10 s lease: the closed link tells
        assert noticed_after_s < 1.0


@pytest.mark.slow
async def test_frozen_peer_goes_stale_then_vanishes_after_its_lease(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    port_1, port_2 = unused_tcp_port_factory(), unused_tcp_port_factory()
    async with (
        local_drone(tmp_path, ep(port_1), stale_after_s=0.5) as me,
        peer_process(tmp_path, 2, ep(port_2), ep(port_1), lease_ms=2000) as peer,
    ):
        await wait_until_async("drone 2", lambda: 2 in me.alive_peers and 2 in me.peers(), 10.0)
        me.drain_peer_events()
        os.kill(peer.proc.pid, signal.SIGSTOP)  # frozen: its link stays open, it says nothing
        try:
            frozen_at = time.monotonic()
            await wait_until_async("drone 2's state to go stale", lambda: 2 not in me.peers(), 5.0)
            stale_after_s = time.monotonic() - frozen_at
            assert 2 in me.alive_peers  # its session still holds the token ...
            await wait_until_async("the lease to expire", lambda: 2 not in me.alive_peers, 10.0)
            vanished_after_s = time.monotonic() - frozen_at
        finally:
            os.kill(peer.proc.pid, signal.SIGCONT)
        kinds = [e.kind for e in me.drain_peer_events() if e.drone_id == 2]
        assert kinds == [PeerEventKind.STALE, PeerEventKind.VANISHED]
        assert stale_after_s < 1.5
        assert 1.0 < vanished_after_s < 6.0  # ... until the 2 s lease runs out


@pytest.mark.slow
async def test_malformed_burst_is_dropped_and_counted_while_valid_traffic_flows(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    port_1, port_2, port_3 = (unused_tcp_port_factory() for _ in range(3))
    async with (
        local_drone(tmp_path, ep(port_1)) as me,
        peer_process(tmp_path, 2, ep(port_2), ep(port_1)) as peer,
        Bus.open(BusConfig(listen=[ep(port_3)], connect=[ep(port_1), ep(port_2)])) as attacker,
    ):
        await wait_until_async("drone 2's state", lambda: 2 in me.peers(), 10.0)
        seq_before = me.peers()[2].seq
        valid = json.loads(encode(me.peers()[2]))
        burst: list[tuple[str, bytes, DropReason]] = []
        state_key_2, state_key_7 = KEYS.drone(2, Channel.STATE), KEYS.drone(7, Channel.STATE)
        for i in range(50):
            burst.append((state_key_7, os.urandom(40 + i), DropReason.NOT_JSON))
            burst.append(
                (state_key_7, json.dumps({"v": 1, "type": "state"}).encode(), DropReason.BAD_SCHEMA)
            )
            burst.append(
                (
                    state_key_7,
                    json.dumps({**valid, "sender": 7, "x_m": math.nan}).encode(),
                    DropReason.NON_FINITE,
                )
            )
            # drone 2 impersonated from another node: claims sender 3 on drone 2's key...
            burst.append(
                (
                    state_key_2,
                    json.dumps({**valid, "sender": 3}).encode(),
                    DropReason.SPOOFED_SENDER,
                )
            )
            # ... and drone 2's identity on drone 7's key
            burst.append(
                (
                    state_key_7,
                    json.dumps({**valid, "seq": 10**9}).encode(),
                    DropReason.SPOOFED_SENDER,
                )
            )
            burst.append(
                (
                    KEYS.drone(2, Channel.ALERT),
                    json.dumps({**valid}).encode(),
                    DropReason.WRONG_CHANNEL,
                )
            )
        # drone 3, a member of the swarm, speaks as drone 2: its state with a huge seq, an alert
        member_3 = drone_auth(tmp_path, MISSION, 3, [1, 2, 3])
        as_2 = [(state_key_2, json.dumps({**valid, "seq": 2**62, "x_m": 999.0}).encode()),
                (KEYS.drone(2, Channel.ALERT), encode(target_alert(
                    2, AlertKind.CONFIRMED, make_target_id(2, 9), 1.0, 1.0,
                    ring_radius_m=15.0).model_copy(update={"seq": 2**62})))]
        # wait until the attacker is connected to both drones so the burst is not lost
        await wait_until_async("the attacker to connect", lambda: len(attacker.peers()) >= 2, 10.0)
        for key, payload, _ in burst:  # an outsider: no tag (an outsider's huge seq among them)
            attacker.put(key, payload)
        for key, payload in as_2:
            attacker.put(key, payload, attachment=member_3.tag(key, payload))

        # every one is refused at the tag, before any parsing: drone 7 has no key in the plan,
        # drone 2's messages carry no tag of drone 2's (or drone 3's instead)
        def expected_at(receiver: int) -> dict[str, int]:
            counts: dict[str, int] = {}
            for key, _, _ in burst:
                sender = KEYS.parse(key).drone_id  # type: ignore[union-attr]
                if sender != receiver:
                    reason = "unsigned" if sender in (1, 2, 3) else "no_trusted_key"
                    counts[reason] = counts.get(reason, 0) + 1
            if receiver != 2:
                counts["bad_signature"] = len(as_2)
            return counts

        expected = expected_at(1)
        assert expected["unsigned"] > 0 and expected["no_trusted_key"] > 0
        # every sample is checked as it arrives (before any queue), so every one is counted
        await wait_until_async("the whole burst counted",
                               lambda: dict(me.teammate_refusals) == expected, 10.0)
        assert dict(me.drops) == expected
        await wait_until_async("valid states", lambda: me.peers()[2].seq > seq_before + 1_000_000,
                               10.0)
        assert 7 not in me.peers() and 3 not in me.peers()
        assert me.peers()[2].x_m == 20.0  # the spoofed copies never replaced drone 2's state
        assert not me.drain_alerts()
        # the teammate process got the burst too (its own key's copies it ignores), flies on
        for _ in range(100):
            report = await peer.report()
            drops_2: dict[str, int] = report["drops"]  # type: ignore[assignment]
            if drops_2 == expected_at(2):
                break
            await asyncio.sleep(0.05)
        assert drops_2 == expected_at(2)
        assert "1" in report["peers"]  # type: ignore[operator]
