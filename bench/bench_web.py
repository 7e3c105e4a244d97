"""`groundstation web` under load: N drones' tagged states at R Hz reach the pages; server CPU.

    .venv/bin/python bench/bench_web.py [--drones 50] [--rate-hz 10] [--window-s 20]
                                        [--pages 1] [--browser] [--interval 0.25]

The server is a real `groundstation web --mission bench` process (loopback, its own zenoh
session). This process plays the swarm: `--sessions` zenoh sessions (default 5, a tenth of the
drones each; the server's receiving side is the same as from one session per drone), each putting
its drones' `DroneState`s at `--rate-hz`, every one encoded with `swarmcore.wire.encode` and
tagged for the ground station with the drone's own node key (`NodeAuth.tag`, keys made for the run
in a temporary directory), so the server checks a real tag on every state (CheckedDecoder). The
states move (each drone on its own circle) and carry the sender's wall-clock seq.

Pages: `--pages` websocket clients (aiohttp) in this process read every frame the server pushes;
with `--browser`, a headless Debian chromium (selenium) opens the page as well, and the page's
frame counter (`body[data-frame]`, set by map.js once it drew a frame) is read at the start and
the end of the window.

Measured over `--window-s` after a 3 s warm-up:
- server CPU: user+system seconds of the server process per wall second, from /proc/PID/stat
  (cores; 0.10 = 10 % of one core), and its resident memory at the end;
- push rate: frames a second each websocket page received, their mean size;
- freshness: in each frame, the drones whose state is at most 0.5 s old; the minimum over the
  frames after the warm-up (all N: every drone's state reached the page in every frame);
- states fed: puts a second this process achieved (it may fall behind on a busy machine: then
  the figure says so).
Every process it starts is stopped at the end, also on failure. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import aiohttp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundstation.processes import free_port  # noqa: E402
from swarmcore.auth import generate_key_pair  # noqa: E402
from swarmcore.bus import Bus, BusConfig  # noqa: E402
from swarmcore.nodeauth import (  # noqa: E402
    NodeAuth,
    SeqClock,
    ensure_node_keys,
    load_node_key,
    node_key_name,
)
from swarmcore.wire import Channel, DroneState, Keys, Phase, encode  # noqa: E402

MISSION = "bench"
WARMUP_S = 3.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def state(sysid: int, t: float, seq: int) -> DroneState:
    angle = 0.2 * t + sysid
    cx, cy = 40.0 * (sysid % 10), 40.0 * (sysid // 10)
    return DroneState(sender=sysid, seq=seq, t_s=t, x_m=cx + 15.0 * math.cos(angle),
                      y_m=cy + 15.0 * math.sin(angle), z_m=20.0, yaw_rad=angle + math.pi / 2,
                      vx_m_s=-3.0 * math.sin(angle), vy_m_s=3.0 * math.cos(angle), vz_m_s=0.0,
                      phase=Phase.PATROL, battery_frac=0.8)


async def feed(buses: list[Bus], auths: dict[int, NodeAuth], rate_hz: float, until: float,
               counter: list[int]) -> None:
    keys = Keys(MISSION)
    seqs = SeqClock()
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    tick = 0
    sysids = sorted(auths)
    while time.monotonic() < until:
        now = time.monotonic() - t0
        for i, sysid in enumerate(sysids):
            key = keys.drone(sysid, Channel.STATE)
            payload = encode(state(sysid, now, seqs.next()))
            buses[i % len(buses)].put(key, payload, attachment=auths[sysid].tag(key, payload))
            counter[0] += 1
        tick += 1
        await asyncio.sleep(max(0.0, t0 + tick * period - time.monotonic()))


async def page(url: str, drones: int, start: float, until: float,
               out: dict[str, Any]) -> None:
    frames = 0
    size = 0
    fresh_min = math.inf
    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        while time.monotonic() < until:
            try:
                msg = await asyncio.wait_for(ws.receive(), max(0.01, until - time.monotonic()))
            except TimeoutError:
                break
            if msg.type is not aiohttp.WSMsgType.TEXT:
                break
            if time.monotonic() < start:
                continue
            data = json.loads(msg.data)
            if data["type"] != "frame":
                continue
            frames += 1
            size += len(msg.data)
            fresh = sum(1 for d in data["drones"] if d["age_s"] is not None and d["age_s"] <= 0.5)
            fresh_min = min(fresh_min, fresh)
    span = until - start
    out.update(rate_hz=frames / span, size_kb=size / max(1, frames) / 1024.0,
               fresh_min=fresh_min if frames else 0, drones=drones)


def browser_frames(url: str, window_s: float) -> tuple[Any, Any]:
    """A chromium on the page; returns (driver, read) where read() gives its frame counter."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="bench-web-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                 "--window-size=1400,800"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    driver.get(url)

    def read() -> int:
        return int(driver.execute_script("return Number(document.body.dataset.frame || 0)"))

    return driver, read


def start_server(work: Path, key_dir: Path, endpoint: str, http_port: int,
                 interval_s: float) -> subprocess.Popen[bytes]:
    """`groundstation web --mission bench`, once it printed its address (30 s at most)."""
    log_path = work / "web.log"
    with log_path.open("wb") as log:
        server = subprocess.Popen(
            [sys.executable, "-m", "groundstation.cli", "web", "--mission", MISSION,
             "--key-dir", str(key_dir), "--connect", endpoint, "--http",
             f"127.0.0.1:{http_port}", "--interval", str(interval_s)],
            stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30.0
    while "web: http" not in log_path.read_text():
        if time.monotonic() > deadline or server.poll() is not None:
            server.kill()
            raise RuntimeError(f"groundstation web did not start: {log_path.read_text()}")
        time.sleep(0.1)
    return server


async def measure(args: argparse.Namespace, work: Path, key_dir: Path,
                  auths: dict[int, NodeAuth], servers: list[subprocess.Popen[bytes]],
                  ) -> dict[str, Any]:
    bus_port, http_port = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    endpoint = f"tcp/127.0.0.1:{bus_port}"
    configs = [BusConfig(listen=[endpoint])] + [
        BusConfig(connect=[endpoint]) for _ in range(args.sessions - 1)]
    buses = [await Bus.connect(c) for c in configs]  # the server connects to the first
    driver = None
    try:
        server = await asyncio.to_thread(start_server, work, key_dir, endpoint, http_port,
                                         args.interval)
        servers.append(server)
        url = f"http://127.0.0.1:{http_port}/"
        if args.browser:
            driver, read_frames = await asyncio.to_thread(browser_frames, url, args.window_s)
        t0 = time.monotonic()
        start, until = t0 + WARMUP_S, t0 + WARMUP_S + args.window_s
        counter = [0]
        pages: list[dict[str, Any]] = [{} for _ in range(args.pages)]
        feeder = asyncio.create_task(feed(buses, auths, args.rate_hz, until, counter))
        readers = [asyncio.create_task(page(url.replace("http", "ws") + "ws", args.drones,
                                            start, until, out)) for out in pages]
        await asyncio.sleep(max(0.0, start - time.monotonic()))
        cpu0, fed0 = cpu_s(server.pid), counter[0]
        page0 = read_frames() if driver is not None else 0
        await asyncio.sleep(max(0.0, until - time.monotonic()))
        cpu1, fed1 = cpu_s(server.pid), counter[0]
        page1 = read_frames() if driver is not None else 0
        memory = rss_mb(server.pid)
        await asyncio.gather(feeder, *readers)
        return {
            "drones": args.drones, "rate_hz": args.rate_hz, "window_s": args.window_s,
            "interval_s": args.interval,
            "server_cores": (cpu1 - cpu0) / args.window_s, "server_rss_mb": memory,
            "fed_per_s": (fed1 - fed0) / args.window_s, "pages": pages,
            "browser_frames_per_s": (page1 - page0) / args.window_s if driver else None,
        }
    finally:
        if driver is not None:
            driver.quit()
        for bus in buses:
            await bus.aclose()


def run(args: argparse.Namespace) -> dict[str, Any]:
    work = Path(tempfile.mkdtemp(prefix="bench-web-"))
    servers: list[subprocess.Popen[bytes]] = []
    try:
        key_dir = work / "keys"
        generate_key_pair(key_dir)
        sysids = list(range(1, args.drones + 1))
        public, _ = ensure_node_keys(key_dir, [0, *sysids])
        auths = {s: NodeAuth(load_node_key(key_dir / node_key_name(s)), s, MISSION,
                             {0: public[0], s: public[s]}) for s in sysids}
        return asyncio.run(measure(args, work, key_dir, auths, servers))
    finally:
        for server in servers:
            if server.poll() is not None:
                continue
            server.terminate()
            try:
                server.wait(10.0)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(5.0)
        shutil.rmtree(work, ignore_errors=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--drones", type=int, default=50)
    p.add_argument("--rate-hz", type=float, default=10.0)
    p.add_argument("--window-s", type=float, default=20.0)
    p.add_argument("--sessions", type=int, default=5)
    p.add_argument("--pages", type=int, default=1)
    p.add_argument("--interval", type=float, default=0.25, help="the server's --interval")
    p.add_argument("--browser", action="store_true", help="also a headless chromium page")
    args = p.parse_args()
    if not (1 <= args.drones <= 250 and 1 <= args.sessions <= args.drones
            and 0 < args.rate_hz <= 50 and 1 <= args.window_s <= 600 and 1 <= args.pages <= 20):
        p.error("--drones 1..250, --sessions 1..drones, --rate-hz 0..50, --window-s 1..600, "
                "--pages 1..20")
    result = run(args)
    print(f"groundstation web, {result['drones']} drones' tagged states at "
          f"{result['rate_hz']:g} Hz, pushed every {result['interval_s']:g} s, "
          f"{result['window_s']:g} s window\n")
    print("| states fed /s | server CPU (cores) | server RSS MB | page | frames /s | "
          "frame KB | fresh drones (min) |")
    print("|---|---|---|---|---|---|---|")
    for i, pg in enumerate(result["pages"]):
        print(f"| {result['fed_per_s']:.0f} | {result['server_cores']:.3f} | "
              f"{result['server_rss_mb']:.0f} | websocket {i + 1} | {pg['rate_hz']:.2f} | "
              f"{pg['size_kb']:.1f} | {pg['fresh_min']} of {pg['drones']} |")
    if result["browser_frames_per_s"] is not None:
        print(f"| | | | chromium (drawn) | {result['browser_frames_per_s']:.2f} | | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
