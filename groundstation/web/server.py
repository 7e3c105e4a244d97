"""`groundstation web`: the live map of the mission in a browser, and the operator's buttons.

    groundstation web plan/ --connect tcp/10.0.0.11:7447           # http://127.0.0.1:8080/
    groundstation web plan/ --http 0.0.0.0:8080 --connect ...      # open to the field network
    groundstation web --mission paper --http 127.0.0.1:0 --read-only

It reads the bus as `groundstation monitor` does (`monitor.watch` with the ground station's node
key: states and alerts that do not carry their sender's tag are dropped and counted, never shown)
into a `mapdata.MapView`, and pushes a frame to every open page over a websocket (`/ws`) every
`--interval` seconds (default 0.25: 4 Hz). A page that connects, or reconnects, first gets the
plan's layer and a snapshot with every drone's trail. Several pages at once: each has its own
sender, which sends the newest frame and skips those it was too slow for.

The page's buttons (start, abort, return, resume; return and resume for every drone or one)
each ask for a confirmation on the page, then go over the websocket as a `mapdata.PageCommand`;
the server signs each as the ground station's command (`operate.send_command` with the key of
`--key-dir`) and answers with an `ack` frame. A malformed or unknown message gets an `error`
frame and nothing is sent. `--read-only` refuses every command.

Everything the page needs is served from the package (`groundstation/web/static/`: HTML, CSS,
vanilla JS drawing SVG): no CDN, no tile server. `--background IMAGE --background-bounds
W,S,E,N` lays an image (a local file, served at `/background`, or an http(s) URL the browser
fetches itself) under the map, its corners in mission-frame metres.

The HTTP server listens on 127.0.0.1 unless `--http` says otherwise. There is no login: whoever
reaches the page can press abort. A websocket whose Origin is not the page's own host is refused
(another site open in the operator's browser cannot drive the buttons).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSCloseCode, WSMsgType, web

from groundstation.monitor import DEFAULT_STALE_S, SwarmView, watch
from groundstation.operate import command_message, send_command, start_message
from groundstation.web.mapdata import (
    Background,
    CommandRefused,
    MapView,
    PageCommand,
    frame,
    parse_command,
    plan_layer,
)
from swarmcore.auth import Signer
from swarmcore.bus import Bus, BusConfig
from swarmcore.nodeauth import NodeAuth
from swarmcore.plan import Plan
from swarmcore.wire import CommandKind, Keys, MissionCommand, MissionStart

logger = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
DEFAULT_HTTP = "127.0.0.1:8080"
DEFAULT_INTERVAL_S = 0.25
COMMAND_REPEAT = 5
COMMAND_INTERVAL_S = 0.2
SEND_TIMEOUT_S = 5.0  # a page that takes longer to take a frame is dropped


class LiveMap:
    """The pages' hub: the view folded from the bus, the newest frame, the commands."""

    def __init__(self, keys: Keys, plan: Plan | None, *, signer: Signer | None,
                 bus: Bus | None, stale_after_s: float = DEFAULT_STALE_S,
                 background: Background | None = None) -> None:
        self.keys = keys
        self.plan = plan
        self.signer = signer  # None: read-only
        self.bus = bus
        self.stale_after_s = stale_after_s
        self.background = background
        self.view = MapView()
        self.layer = plan_layer(plan, keys.mission)
        if background is not None:
            self.layer["background"] = background.layer()
        self.layer["read_only"] = signer is None
        self.fov_deg = float(self.layer["fov_deg"])
        self.drones = frozenset(plan.drones) if plan is not None else None
        self.seq = 0
        self.latest = json.dumps(self._frame(time.monotonic()))
        self._changed = asyncio.Event()
        self.pages: set[web.WebSocketResponse] = set()
        self.commands_sent = 0
        self.refused = 0

    def _frame(self, now_s: float, trails: bool = False) -> dict[str, Any]:
        return frame(self.view, now_s, stale_after_s=self.stale_after_s, fov_deg=self.fov_deg,
                     seq=self.seq, trails=trails)

    def on_frame(self, view: SwarmView, now_s: float) -> None:
        """`watch`'s frame callback: record trails, make the frame, wake every page."""
        del view  # it is self.view
        self.view.record_trails()
        self.seq += 1
        self.latest = json.dumps(self._frame(now_s))
        changed, self._changed = self._changed, asyncio.Event()
        changed.set()

    async def next_frame(self, seen: int) -> tuple[int, str]:
        """The newest frame once it is newer than `seen`."""
        while self.seq == seen:
            await self._changed.wait()
        return self.seq, self.latest

    # ---------------------------------------------------------------- commands
    async def command(self, text: str | bytes) -> dict[str, Any]:
        """Run one message from a page; the reply frame (an ack, or an error: nothing sent)."""
        parsed = parse_command(text, self.drones)
        if isinstance(parsed, PageCommand) and (self.signer is None or self.bus is None):
            parsed = CommandRefused("this map is read-only (--read-only)", parsed.id)
        if isinstance(parsed, CommandRefused):
            self.refused += 1
            logger.warning("page message refused: %s", parsed.reason)
            return parsed.frame()
        assert self.signer is not None and self.bus is not None
        message: MissionStart | MissionCommand
        if parsed.kind == "start":
            message = start_message(time.time() + parsed.in_s)
        else:
            message = command_message(CommandKind(parsed.kind), "operator (web)")
        drones = [] if parsed.drone is None else [parsed.drone]
        logger.warning("operator command from the web page: %s to %s", parsed.kind,
                       f"drone {parsed.drone}" if drones else "every drone")
        report = await send_command(self.bus, self.keys, message, signer=self.signer,
                                    drones=drones, repeat=COMMAND_REPEAT,
                                    interval_s=COMMAND_INTERVAL_S, wait_s=0.0)
        self.commands_sent += 1
        return {"type": "ack", "id": parsed.id, "kind": parsed.kind, "drone": parsed.drone,
                "puts": report.puts}

    # ---------------------------------------------------------------- HTTP
    def app(self) -> web.Application:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/layer.json", self._layer)
        app.router.add_get("/ws", self._websocket)
        if self.background is not None and not self.background.is_url:
            app.router.add_get("/background", self._background)
        app.router.add_static("/static", STATIC)
        app.on_shutdown.append(self._close_pages)
        return app

    async def _close_pages(self, app: web.Application) -> None:
        for ws in list(self.pages):
            await ws.close(code=WSCloseCode.GOING_AWAY, message=b"server shutdown")

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    async def _background(self, request: web.Request) -> web.StreamResponse:
        assert self.background is not None
        return web.FileResponse(Path(self.background.source))

    async def _layer(self, request: web.Request) -> web.Response:
        return web.json_response(self.layer)

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            logger.warning("websocket from origin %s refused (page host %s)", origin,
                           request.host)
            raise web.HTTPForbidden(text="cross-origin websocket refused")
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=64 * 1024)
        await ws.prepare(request)
        self.pages.add(ws)
        try:
            await ws.send_json({"type": "layer", "layer": self.layer})
            await ws.send_str(json.dumps(self._frame(time.monotonic(), trails=True)))
            sender = asyncio.create_task(self._push(ws))
            try:
                await self._receive(ws)
            finally:
                sender.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await sender
        finally:
            self.pages.discard(ws)
        return ws

    async def _push(self, ws: web.WebSocketResponse) -> None:
        seen = self.seq
        while not ws.closed:
            seen, text = await self.next_frame(seen)
            try:
                await asyncio.wait_for(ws.send_str(text), SEND_TIMEOUT_S)
            except (TimeoutError, ConnectionError):
                await ws.close()
                return

    async def _receive(self, ws: web.WebSocketResponse) -> None:
        async for msg in ws:
            if msg.type is WSMsgType.TEXT:
                reply = await self.command(msg.data)
            elif msg.type is WSMsgType.BINARY:
                self.refused += 1
                reply = CommandRefused("binary frames are not commands").frame()
            else:
                continue
            if not ws.closed:
                await ws.send_json(reply)


async def serve(bus_config: BusConfig, keys: Keys, plan: Plan | None, *, auth: NodeAuth,
                signer: Signer | None, host: str, port: int, interval_s: float,
                stale_after_s: float, background: Background | None,
                duration_s: float | None = None) -> None:
    """Open the bus, serve the map until cancelled (or `duration_s`)."""
    async with Bus.open(bus_config) as bus:
        live = LiveMap(keys, plan, signer=signer, bus=bus, stale_after_s=stale_after_s,
                       background=background)
        runner = web.AppRunner(live.app(), access_log=None, shutdown_timeout=2.0)
        await runner.setup()
        try:
            site = web.TCPSite(runner, host, port)
            await site.start()
            for address in runner.addresses:
                shown = f"[{address[0]}]" if ":" in str(address[0]) else address[0]
                print(f"web: http://{shown}:{address[1]}/  (mission {keys.mission})",
                      flush=True)
            await watch(bus, keys, duration_s=duration_s, interval_s=interval_s,
                        on_frame=live.on_frame, view=live.view, auth=auth)
        finally:
            await runner.cleanup()
