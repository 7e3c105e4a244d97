"""`groundstation web` as a process on a real zenoh session: this test's session plays the drones
(tagged states, an untagged one) and listens on the command keys. Pages are websocket clients
(aiohttp's) and, for the reconnection, a headless chromium."""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import time
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from groundstation.processes import free_port
from swarmcore.auth import PUBLIC_KEY_FILE, Verifier, generate_key_pair, read_public_key
from swarmcore.bus import Bus, BusConfig, QueueMode
from swarmcore.nodeauth import SeqClock
from swarmcore.wire import Channel, Keys, MissionCommand, WireDecoder, encode
from tests.integration.web.browser import chromium, read_page, start_web, stop
from tests.support.keys import drone_auth
from tests.support.states import drone_state
from tests.support.waits import wait_until, wait_until_async

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

MISSION = "webtest"
KEYS = Keys(MISSION)


@dataclass
class Web:
    proc: subprocess.Popen[bytes]
    url: str
    bus_port: int
    work: Path
    args: list[str]


def _web_args(work: Path, bus_port: int, http_port: int) -> list[str]:
    return ["--mission", MISSION, "--key-dir", str(work / "keys"), "--connect",
            f"tcp/127.0.0.1:{bus_port}", "--http", f"127.0.0.1:{http_port}"]


@pytest.fixture(scope="module")
def web(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Web]:
    work = tmp_path_factory.mktemp("webserver")
    generate_key_pair(work / "keys")
    for sysid in (1, 2):
        drone_auth(work, MISSION, sysid, [1, 2])  # node keys for the gs and drones 1, 2
    bus_port, http_port = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    args = _web_args(work, bus_port, http_port)
    server = Web(start_web(args, work / "web.log"), f"http://127.0.0.1:{http_port}", bus_port,
                 work, args)
    try:
        yield server
    finally:
        stop(server.proc)  # the one running now (the reconnection test starts a new one)


@pytest.fixture
async def drones(web: Web) -> AsyncIterator[Bus]:
    """The drones' side: a session the web server connects to, listening on its port."""
    async with Bus.open(BusConfig(listen=[f"tcp/127.0.0.1:{web.bus_port}"])) as bus:
        await wait_until_async("the web server's session", lambda: bool(bus.peers()), 20.0)
        yield bus


async def _next(ws: aiohttp.ClientWebSocketResponse, kind: str, timeout_s: float = 10.0,
                ) -> dict[str, Any]:
    """The next message of type `kind` (frames of other types are skipped)."""
    deadline = time.monotonic() + timeout_s
    while True:
        message = await asyncio.wait_for(ws.receive_json(), max(0.01, deadline - time.monotonic()))
        if message["type"] == kind:
            return dict(message)


async def test_a_page_is_pushed_tagged_states_at_2_hz_or_more_never_untagged_ones(
        web: Web, drones: Bus) -> None:
    auth1 = drone_auth(web.work, MISSION, 1, [1, 2])
    seqs = SeqClock()
    async with aiohttp.ClientSession() as http, http.ws_connect(web.url + "/ws") as ws:
        layer = await _next(ws, "layer")
        assert layer["layer"]["mission"] == MISSION and not layer["layer"]["read_only"]
        await _next(ws, "snapshot")
        frames: list[dict[str, Any]] = []
        for i in range(100):  # bounded: at most 100 states, 10 s
            key1, key2 = KEYS.drone(1, Channel.STATE), KEYS.drone(2, Channel.STATE)
            payload1 = encode(drone_state(1, 1.0 * i, 2.0, seq=seqs.next()))
            drones.put(key1, payload1, attachment=auth1.tag(key1, payload1))
            drones.put(key2, encode(drone_state(2, 5.0, 5.0, seq=seqs.next())))  # no tag
            frames.append(await _next(ws, "frame"))
            if len(frames) >= 8 and any(d["id"] == 1 for d in frames[-1]["drones"]):
                break
        shown = {d["id"]: d for d in frames[-1]["drones"]}
        assert set(shown) == {1}, "an untagged state was shown"
        assert shown[1]["phase"] == "patrol" and shown[1]["link"] == "ok"
        assert shown[1]["footprint"] is not None and len(shown[1]["footprint"]) == 4
        span_s = frames[-1]["t"] - frames[-6]["t"]
        assert 5 / span_s >= 2.0, f"5 frames in {span_s:.2f} s"


async def test_bad_messages_get_an_error_frame_and_nothing_reaches_the_drones(
        web: Web, drones: Bus) -> None:
    bad: list[str | bytes] = [
        "not json", "[1, 2]", json.dumps({"type": "hello"}),
        json.dumps({"type": "command", "kind": "selfdestruct"}),
        json.dumps({"type": "command", "kind": "abort", "drone": 999}),
        json.dumps({"type": "command", "kind": "abort", "extra": 1}),
        json.dumps({"type": "command", "kind": "start", "in_s": -5}),
        json.dumps({"type": "command", "kind": "start", "drone": 1}),
        json.dumps({"type": "command", "kind": "abort", "pad": "x" * 5000}),
        b"\x00\x01binary",
    ]
    decoder = WireDecoder(KEYS)
    async with (
        drones.subscribe(f"{KEYS.root}/**", QueueMode.FIFO) as sent,
        aiohttp.ClientSession() as http,
        http.ws_connect(web.url + "/ws") as ws,
    ):
        await _next(ws, "snapshot")
        for message in bad:
            if isinstance(message, bytes):
                await ws.send_bytes(message)
            else:
                await ws.send_str(message)
            error = await _next(ws, "error")
            assert error["error"], message
        await ws.send_str(json.dumps({"type": "command", "kind": "abort", "id": 7}))
        ack = await _next(ws, "ack")
        assert ack["id"] == 7 and ack["kind"] == "abort" and ack["puts"] >= 1
        # what reached the bus: the abort, signed by the ground station's key, and nothing else
        first = await asyncio.wait_for(sent.get(), 5.0)
        assert first is not None and first.key == KEYS.broadcast_cmd
        command = decoder.decode(first.key, first.payload)
        assert isinstance(command, MissionCommand) and command.kind.value == "abort"
        verifier = Verifier(read_public_key(web.work / "keys" / PUBLIC_KEY_FILE))
        assert verifier.check(first.key, command) is None
        while (more := sent.get_nowait()) is not None:  # the repeats of the same abort only
            assert more.key == KEYS.broadcast_cmd
            again = decoder.decode(more.key, more.payload)
            assert isinstance(again, MissionCommand) and again.kind.value == "abort"


async def test_a_websocket_from_another_origin_is_refused(web: Web) -> None:
    async with aiohttp.ClientSession() as http:
        with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
            await http.ws_connect(web.url + "/ws", headers={"Origin": "http://evil.example"})
        assert refused.value.status == 403


async def test_several_pages_at_once(web: Web) -> None:
    async with aiohttp.ClientSession() as http:
        pages = [await http.ws_connect(web.url + "/ws") for _ in range(3)]
        try:
            seqs = [[(await _next(ws, "frame"))["seq"] for _ in range(3)] for ws in pages]
            assert all(s == sorted(s) and len(set(s)) == 3 for s in seqs), seqs
        finally:
            for ws in pages:
                await ws.close()


@pytest.mark.slow
def test_a_page_that_loses_its_server_says_so_and_reconnects(web: Web) -> None:
    with chromium() as driver:
        driver.get(web.url + "/")
        wait_until("the page connected", lambda: read_page(driver)["conn"] == "open", 20.0)
        stop(web.proc)
        wait_until("the page says the connection is lost",
                   lambda: read_page(driver)["conn"] == "lost", 20.0)
        assert "connection lost" in driver.find_element("id", "conn").text
        web.proc = start_web(web.args, web.work / "web2.log")
        wait_until("the page reconnected", lambda: read_page(driver)["conn"] == "open", 20.0)
        assert read_page(driver)["mission"] == MISSION
