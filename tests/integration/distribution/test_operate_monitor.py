"""start / abort / return reach a drone's comms; the monitor sees drones publish and vanish.
Real zenoh sessions on loopback; the ground-station commands also as real processes."""

from __future__ import annotations

import asyncio
import contextlib
import os
import sys
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from companion.comms import DroneComms
from groundstation.monitor import SwarmView, render, watch
from groundstation.operate import command_message, send_command
from swarmcore.auth import Verifier
from swarmcore.bus import Bus, BusConfig
from swarmcore.clock import ScaledClock
from swarmcore.nodeauth import ground_station_auth
from swarmcore.plan import save_plan
from swarmcore.wire import CommandKind, Keys, MissionCommand, MissionStart
from tests.integration.distribution.helpers import ROOT
from tests.support.comms import ep, running
from tests.support.keys import drone_auth, gs_signer
from tests.support.states import drone_state
from tests.support.waits import wait_until_async
from tests.unit.distribution.plans import make_plan

pytestmark = pytest.mark.integration
MISSION = "optest"
KEYS = Keys(MISSION)


async def groundstation(*args: str, timeout_s: float = 30.0) -> tuple[int, str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "groundstation.cli", *args,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, env=env, cwd=ROOT)
    out, err = await asyncio.wait_for(proc.communicate(), timeout_s)
    assert proc.returncode is not None
    return proc.returncode, out.decode(), err.decode()


def collector(
    comms: DroneComms, into: list[MissionStart | MissionCommand]
) -> Callable[[], bool]:
    """A predicate that moves the drone's received commands into `into`: True once any came."""

    def collect() -> bool:
        into.extend(comms.drain_commands())
        return bool(into)

    return collect


@contextlib.asynccontextmanager
async def drone(
    sysid: int, port: int, x_m: float = 0.0, *, work: Path, trust: str | None = None
) -> AsyncIterator[DroneComms]:
    """A drone's comms on its own session: its token, its state at 20 Hz (tagged with its node
    key in `work`/keys), its inbox of the commands signed by the ground station key `trust`."""
    clock = ScaledClock()
    async with Bus.open(BusConfig(listen=[ep(port)])) as bus:
        comms = DroneComms(bus, KEYS, sysid, clock, state_rate_hz=20.0,
                           verifier=Verifier(trust), auth=drone_auth(work, MISSION, sysid, [1, 2]))
        async with running(comms, drone_state(sysid, x_m, 5.0, battery=0.75)):
            yield comms


async def test_start_from_the_cli_reaches_a_drone_with_one_start_time(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    port = unused_tcp_port_factory()
    received: list[MissionStart | MissionCommand] = []
    async with drone(1, port, work=tmp_path, trust=gs_signer(tmp_path).public_key_hex) as comms:
        before = time.time()
        rc, out, err = await groundstation(
            "start", "--mission", MISSION, "--connect", ep(port), "--in", "30",
            "--repeat", "4", "--interval", "0.1", "--key-dir", str(tmp_path / "keys"))
        assert rc == 0, err
        assert "drones seen: [1]" in out
        await wait_until_async("the start command", collector(comms, received), 5)
        await asyncio.sleep(0.3)  # let the remaining repeats in (they are counted, not needed)
        collector(comms, received)()
    starts = [c for c in received if isinstance(c, MissionStart)]
    assert 1 <= len(starts) <= 4 and len(starts) == len(received)
    assert len({s.start_unix_s for s in starts}) == 1  # repeats carry the same time
    assert before + 30 <= starts[0].start_unix_s <= time.time() + 30


async def test_abort_to_one_drone_and_return_to_all_reach_their_drones(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    ports = [unused_tcp_port_factory(), unused_tcp_port_factory()]
    config = BusConfig(listen=[ep(unused_tcp_port_factory())], connect=[ep(p) for p in ports])
    gs = gs_signer(tmp_path)
    trust = gs.public_key_hex
    async with drone(1, ports[0], work=tmp_path, trust=trust) as one, \
            drone(2, ports[1], work=tmp_path, trust=trust) as two, Bus.open(config) as bus:
        report = await send_command(bus, KEYS, command_message(CommandKind.ABORT, "test"),
                                    signer=gs, drones=[2], expect=[2], repeat=3,
                                    interval_s=0.05)
        assert 2 in report.seen and report.puts == 3
        got: list[MissionStart | MissionCommand] = []
        await wait_until_async("the abort on drone 2's key", collector(two, got), 5)
        assert {(c.kind, c.reason) for c in got if isinstance(c, MissionCommand)} == {
            (CommandKind.ABORT, "test")}
        await send_command(bus, KEYS, command_message(CommandKind.RETURN), signer=gs,
                           expect=[1, 2], repeat=3, interval_s=0.05)
        firsts: list[MissionStart | MissionCommand] = []
        seconds: list[MissionStart | MissionCommand] = []

        got_one, got_two = collector(one, firsts), collector(two, seconds)
        await wait_until_async("the return on the broadcast key", lambda: got_one() & got_two(), 5)
        assert not [c for c in firsts if isinstance(c, MissionCommand)
                    and c.kind is CommandKind.ABORT]  # drone 1 never got drone 2's abort
    for commands in (firsts, seconds):
        assert {c.kind for c in commands if isinstance(c, MissionCommand)} >= {CommandKind.RETURN}


async def test_return_from_the_cli_says_which_planned_drones_were_not_seen(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    plan = make_plan(2, mission=MISSION)
    save_plan(plan, tmp_path / "plan.yaml")
    port = unused_tcp_port_factory()
    async with drone(1, port, work=tmp_path, trust=gs_signer(tmp_path).public_key_hex) as comms:
        rc, out, err = await groundstation(
            "return", str(tmp_path), "--connect", ep(port), "--wait", "1.5", "--repeat", "2",
            "--key-dir", str(tmp_path / "keys"))
        await wait_until_async("the return command", lambda: bool(comms.drain_commands()), 5)
    assert rc == 1
    assert "drones seen: [1]" in out
    assert err.strip() == "return: not seen on the bus: [2] (sent anyway)"


async def test_monitor_once_shows_two_drones_then_one_vanishing(
    tmp_path: Path, unused_tcp_port_factory: Callable[[], int],
) -> None:
    ports = [unused_tcp_port_factory(), unused_tcp_port_factory()]
    async with drone(1, ports[0], work=tmp_path, x_m=11.0), \
            drone(2, ports[1], work=tmp_path, x_m=22.0):
        rc, out, err = await groundstation(
            "monitor", "--mission", MISSION, "--once", "--duration", "2",
            "--key-dir", str(tmp_path / "keys"), *[a for p in ports for a in ("--connect", ep(p))])
        assert rc == 0, err
        lines = out.strip().splitlines()
        assert lines[0].startswith(f"mission {MISSION}  drones 2 (ok 2)  targets 0")
        rows = {line.split()[0]: line.split() for line in lines[2:]}
        assert rows["1"][:8] == ["1", "ok", "patrol", "none", "11.0", "5.0", "20.0", "75%"]
        assert rows["2"][:5] == ["2", "ok", "patrol", "none", "22.0"]
        assert float(rows["1"][8]) < 1.0  # link age: states arrive at 20 Hz

    # in-process, one drone going away while watched
    frames: list[str] = []
    view = SwarmView()
    config = BusConfig(listen=[ep(unused_tcp_port_factory())], connect=[ep(p) for p in ports])
    async with drone(1, ports[0], work=tmp_path), Bus.open(config) as bus:
        t0 = time.monotonic()
        watcher = asyncio.create_task(watch(
            bus, KEYS, duration_s=None, interval_s=0.1, view=view,
            auth=ground_station_auth(tmp_path / "keys", MISSION, [1, 2]),
            on_frame=lambda v, now: frames.append(render(v, now, MISSION))))
        async with drone(2, ports[1], work=tmp_path):
            await wait_until_async("both drones ok",
                                   lambda: {1, 2} <= {s for s, d in view.drones.items()
                                                      if d.link(time.monotonic(), 2.0) == "ok"},
                                   10)
        await wait_until_async("drone 2 gone", lambda: view.drones[2].alive is False, 5)
        vanished_after_s = time.monotonic() - t0
        await asyncio.sleep(0.25)
        watcher.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await watcher
    last = {line.split()[0]: line.split() for line in frames[-1].splitlines()[2:]}
    assert last["1"][1] == "ok" and last["2"][1] == "gone"
    assert "drones 2 (ok 1)" in frames[-1].splitlines()[0]
    assert vanished_after_s < 10


def test_monitor_on_a_terminal_redraws_in_place(tmp_path: Path, unused_tcp_port: int) -> None:
    import pty

    from swarmcore.nodeauth import generate_node_key

    generate_node_key(tmp_path / "keys", 0)
    import subprocess

    leader, follower = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    try:  # a few small frames: they fit the terminal's buffer until read below
        proc = subprocess.run(
            [sys.executable, "-m", "groundstation.cli", "monitor", "--mission", MISSION,
             "--duration", "1.6", "--interval", "0.5", "--listen", ep(unused_tcp_port),
             "--key-dir", str(tmp_path / "keys")],
            stdout=follower, stderr=subprocess.PIPE, env=env, cwd=ROOT, timeout=30, check=False)
    finally:
        os.close(follower)
    chunks = []
    try:
        with contextlib.suppress(OSError):  # EIO once the terminal's other end is closed
            while data := os.read(leader, 65536):
                chunks.append(data)
    finally:
        os.close(leader)
    assert proc.returncode == 0, proc.stderr
    text = b"".join(chunks).decode()
    frames = text.split("\x1b[H\x1b[2J")
    assert text.startswith("\x1b[H\x1b[2J") and len(frames) - 1 >= 3  # every 0.5 s and at the end
    assert all("(no drone seen yet)" in frame for frame in frames[1:])
    assert "---" not in text
