"""No ghost teammates: when the vehicle link is cut, the companion stops publishing its last pose
within 1 s of wall time (it publishes a pose-less DroneStatus in phase link_lost), and a teammate
drops the pose it had at once."""

from __future__ import annotations

import asyncio
import signal
import time
from pathlib import Path

import pytest

from companion.comms.drone_comms import DroneComms, PeerEventKind
from swarmcore.bus import Bus, BusConfig, QueueMode
from swarmcore.clock import ScaledClock
from swarmcore.wire import Channel, DroneState, DroneStatus, Keys, Phase, WireDecoder
from tests.support.flight import Drone, Swarm
from tests.support.plans import make_plan
from tests.support.waits import wait_until_async

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


async def test_link_cut_the_last_pose_stops_within_a_second(
    tmp_path: Path, unused_tcp_port: int
) -> None:
    make_plan(tmp_path / "work", launch_m=[(10.0, -15.0)], mission_id="ghost")
    swarm = Swarm(tmp_path, tmp_path / "work" / "plan", [Drone(1, "px4")], speedup=5.0)
    keys = Keys("ghost")
    config = BusConfig(listen=[f"tcp/127.0.0.1:{unused_tcp_port}"],
                       connect=[f"tcp/127.0.0.1:{swarm.zenoh_ports[1]}"])
    try:
        swarm.start_stubs()
        swarm.start_companions()
        async with Bus.open(config) as bus:
            decoder = WireDecoder(keys)
            states = bus.subscribe_decoded(
                keys.drone(1, Channel.STATE), lambda s: decoder.decode(s.key, s.payload),
                QueueMode.FIFO, 4096,
            )
            teammate = DroneComms(bus, keys, 9, ScaledClock(1.0))
            received: list[tuple[float, object]] = []

            async def collect() -> None:
                async for message in states:
                    received.append((time.monotonic(), message))
                    teammate.dispatch(message)

            task = asyncio.create_task(collect())
            try:
                await wait_until_async("drone 1's state in patrol",
                                       lambda: any(isinstance(m, DroneState)
                                                   and m.phase is Phase.PATROL
                                                   for _, m in received), 120.0)
                assert 1 in teammate.peers()
                swarm.group.children["stub1"].process.send_signal(signal.SIGSTOP)
                cut_s = time.monotonic()
                await wait_until_async("a pose-less status after the cut",
                                       lambda: any(isinstance(m, DroneStatus) and t > cut_s
                                                   for t, m in received), 15.0)
                await asyncio.sleep(2.0)  # and nothing with a pose comes after it
            finally:
                swarm.group.children["stub1"].process.send_signal(signal.SIGCONT)
                task.cancel()
                states.close()
        last_pose_s = max(t for t, m in received if isinstance(m, DroneState))
        assert last_pose_s - cut_s < 1.0, f"a pose {last_pose_s - cut_s:.2f} s after the cut"
        after = [m for t, m in received if t > last_pose_s]
        assert after and all(isinstance(m, DroneStatus) for m in after)
        assert any(isinstance(m, DroneStatus) and m.phase is Phase.LINK_LOST for m in after)
        assert 1 not in teammate.peers()  # the teammate forgot the pose at once
        assert any(e.kind is PeerEventKind.NO_POSE for e in teammate.drain_peer_events())
    finally:
        swarm.group.stop_all()
