"""Companion control-tick jitter and setpoint rate under load, and peer-state latency over zenoh.

    .venv/bin/python bench/bench_agent.py [--quick] [--loads 0,2,4] [--window-s 60]
                                          [--slow-log-loads 0] [--slow-log-s 0.2]
                                          [--log-loop-s 30] [--skip-log-loop]
                                          [--probes 2,3] [--probe-loads 0,2] [--probe-s 20]

Part 1, tick and setpoints: one `companion` against one `sim_vehicle_stub`, both real processes
(`groundstation.simulate.Simulation`: 1 drone, the paper's layout, speed-up 1, stopped after
`--window-s` wall seconds; the mission need not finish), with K CPU burners (busy-loop processes
that end themselves at a deadline) running beside them. Measured:
- tick intervals: differences of consecutive `tick` records' `wall_s` in logs/drone1.jsonl (the
  record is written at the end of each tick, so this is the tick-to-tick period on the wall
  clock), after the first 2 s of ticks: median, p99, max, and `late>1T`, the share of intervals
  longer than two periods (a tick that came more than one period late);
- `cnt late`: the companion's own `late_ticks / ticks` from the `end` record (a tick whose next
  deadline had already passed, by any amount, on the vehicle clock), over the whole run;
- setpoints: every SET_POSITION_TARGET_LOCAL_NED in the companion's logs/drone1.tlog (the
  streamer's sends, wall-clock microsecond stamps, read with pymavlink): the achieved rate over
  the streaming span and the p99 / max interval. This is the sending side; the stub logs no count
  of setpoints it accepted;
- CPU: user+system seconds of the companion and of the stub (from /proc, sampled every second)
  per wall second over the same span as the tick intervals; `CPU others`: cores busy on the
  whole machine (/proc/stat) minus ours, i.e. the other users of a shared machine.
- slow filesystem: the `--slow-log-loads` cases run the same with the log directory on a
  simulated slow filesystem (SAR_SLOW_LOG_WRITE_S: every write and flush of the flight log, the
  tlog and the truth log sleeps `--slow-log-s`, 0.2 s); `ticks logged` = tick records in the
  flight log / ticks the companion counted (records dropped by a full log queue are missing).

Part 2, peer-state latency: P probe processes (this script with `--probe`), each shaped like a
companion's traffic: a `swarmcore.bus` session (peer mode, loopback, multicast off, a full mesh as
`simulate` builds it), a `DroneState` encoded with `swarmcore.wire.encode` published at 10 Hz on
its own state key, every teammate's state received through `Bus.subscribe_decoded` (decoded with
`WireDecoder` on zenoh's thread, LATEST queue) and consumed on the asyncio loop. The sender puts
its wall clock (time.time()) into the message's `t_s` just before encoding; the receiver takes
time.time() when the message comes out of the queue on its loop. Latency = the difference: encode,
zenoh over loopback TCP, decode and validation, the hop onto the receiver's event loop. It is
not the age of a state when the control tick uses it (up to one tick period, 50 ms, more), nor
the age of the pose inside the state (telemetry to the companion adds its own delay). Both ends
share one clock (one machine), so there is no clock-offset error.

Part 3, log writing in this process: a 20 Hz asyncio loop writes what a companion's tick writes
(one `TickRecord` into a `FlightLog`, four frames into a `TlogWriter`) for `--log-loop-s`, with
normal files, then with every write and flush sleeping `--slow-log-s` (the writer threads), then
the old way with the slow files (each record written and flushed by the loop itself, 10 s at
most): the loop's tick intervals, the records found in the file after close, the drops, and how
long close took.

Part 4, the cost of authenticating teammates (swarmcore.nodeauth; `--auth-only` runs just this,
`--skip-auth` leaves it out): in this process, a real `DroneState` as a companion publishes it
(encoded, 400-odd bytes) tagged for N-1 teammates and the ground station (`NodeAuth.tag`) and
checked by a receiver (`NodeAuth.check`), each timed over `--auth-n` repetitions (best of 5
rounds, so a busy machine inflates it least), beside an Ed25519 signature verification of the
same bytes for comparison. Per companion at N drones (states at 10 Hz): (N-1)*10 checks and 10
tags a second; their CPU is compared with `--companion-cpu`, the cores one companion uses at that
swarm size (measured by bench_swarm.py; the default is the 20-drone figure of
docs/benchmarks.md).

Every run is bounded in wall time and stops every process it started (ProcessGroup / Simulation),
also on failure. Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import functools
import json
import math
import os
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.processes import ProcessGroup, free_ports, with_timeout
from groundstation.simulate import Simulation, SimulationSpec
from swarmcore.logrecords import read_jsonl
from swarmcore.logwriter import SLOW_LOG_ENV

__all__ = ["read_jsonl"]  # bench_swarm.py reads the logs through this module

CLK_TCK = os.sysconf("SC_CLK_TCK")
PERIOD_S = 0.05  # the companion's default control rate, 20 Hz
PROBE_MISSION = "benchprobe"
PROBE_RATE_HZ = 10.0  # the companion's default state_rate_hz
TICK_SKIP_S = 2.0


# ---------------------------------------------------------------------------- statistics
def interval_stats(stamps_s: Sequence[float], period_s: float) -> dict[str, float]:
    """Median, p99 and max of the intervals (ms) and the share longer than two periods."""
    if len(stamps_s) < 3:
        return {"n": 0, "median_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan,
                "late_share": math.nan, "rate_hz": math.nan}
    t = np.asarray(stamps_s, dtype=float)
    d = np.diff(t)
    return {
        "n": int(d.size),
        "median_ms": float(np.median(d) * 1e3),
        "p99_ms": float(np.percentile(d, 99) * 1e3),
        "max_ms": float(d.max() * 1e3),
        "late_share": float(np.mean(d > 2.0 * period_s)),
        "rate_hz": float(d.size / (t[-1] - t[0])) if t[-1] > t[0] else math.nan,
    }


def latency_stats(latencies_s: Sequence[float]) -> dict[str, float]:
    if not latencies_s:
        return {"n": 0, "median_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    a = np.asarray(latencies_s, dtype=float) * 1e3
    return {"n": int(a.size), "median_ms": float(np.median(a)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max())}


def tick_walls(records: list[dict[str, Any]]) -> list[float]:
    return [float(r["wall_s"]) for r in records if r.get("kind") == "tick" and "wall_s" in r]


def end_counters(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    ends = [r for r in records if r.get("kind") == "end"]
    return ends[-1].get("counters") if ends else None


def setpoint_stamps(tlog: Path) -> list[float]:
    """Wall times (s) of every SET_POSITION_TARGET_LOCAL_NED in a .tlog (the companion's sends)."""
    if not tlog.exists():
        return []
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(tlog), dialect="common")
    stamps: list[float] = []
    try:
        while True:
            msg = conn.recv_match(type="SET_POSITION_TARGET_LOCAL_NED", blocking=False)
            if msg is None:
                break
            stamps.append(float(msg._timestamp))
    finally:
        conn.close()
    return stamps


def fmt(value: float, digits: int = 1) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def pct(value: float) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{100 * value:.1f} %"


def log_writes(delay_s: float) -> str:
    """The "log writes" column: normal, or the simulated slow filesystem's delay."""
    return f"{1e3 * delay_s:g} ms each" if delay_s > 0 else "normal"


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


# ---------------------------------------------------------------------------- load and CPU
def burner_argv(seconds: float) -> list[str]:
    """A busy loop that ends itself after `seconds` (bounded even if nobody stops it)."""
    code = (f"import time\nend = time.monotonic() + {seconds:.1f}\n"
            "while time.monotonic() < end:\n pass")
    return [sys.executable, "-c", code]


def _proc_cpu_s(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _machine_busy_s() -> float | None:
    """CPU seconds all cores have spent busy since boot (/proc/stat: all but idle, iowait)."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq + steal) / CLK_TCK


def _proc_children(parent: int) -> dict[int, str]:
    """pid -> command line of the direct children of `parent` (scans /proc)."""
    found: dict[int, str] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", encoding="ascii") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            if int(fields[1]) != parent:
                continue
            with open(f"/proc/{entry.name}/cmdline", "rb") as f:
                found[int(entry.name)] = f.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError, ValueError):
            continue
    return found


def classify(cmdline: str) -> str:
    if "companion.cli" in cmdline:
        return "companion"
    if "sim_vehicle_stub" in cmdline:
        return "stub"
    if "--probe" in cmdline:
        return "probe"
    if "-c" in cmdline and "monotonic" in cmdline:
        return "burner"
    return "other"


class CpuSampler:
    """Samples the CPU time of this process's children (by kind), of this process (`self`) and
    of the whole machine every `period_s`, in a thread; `others` = machine - ours."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self.samples: list[tuple[float, dict[int, tuple[str, float]]]] = []
        self._stop = threading.Event()
        self._kinds: dict[int, str] = {}
        self._thread = threading.Thread(target=self._run, name="cpu-sampler", daemon=True)

    def __enter__(self) -> CpuSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        me = os.getpid()
        while not self._stop.is_set():
            now = time.time()
            snapshot: dict[int, tuple[str, float]] = {}
            for pid, cmdline in _proc_children(me).items():
                kind = self._kinds.setdefault(pid, classify(cmdline))
                cpu = _proc_cpu_s(pid)
                if cpu is not None:
                    snapshot[pid] = (kind, cpu)
            snapshot[me] = ("self", time.process_time())
            busy = _machine_busy_s()
            if busy is not None:
                snapshot[-1] = ("machine", busy)
            self.samples.append((now, snapshot))
            self._stop.wait(self.period_s)

    def cores(self, start_s: float, end_s: float) -> dict[str, float]:
        """CPU cores used per kind between the samples nearest `start_s` and `end_s` (wall)."""
        inside = [s for s in self.samples if start_s <= s[0] <= end_s]
        if len(inside) < 2:
            return {}
        first: dict[int, float] = {}
        last: dict[int, tuple[str, float]] = {}
        for _, snapshot in inside:
            for pid, (kind, cpu) in snapshot.items():
                first.setdefault(pid, cpu)
                last[pid] = (kind, cpu)
        span_s = inside[-1][0] - inside[0][0]
        used: dict[str, float] = {}
        for pid, (kind, cpu1) in last.items():
            # a process started or ended inside the window counts while it was seen
            used[kind] = used.get(kind, 0.0) + cpu1 - first[pid]
        cores = {k: v / span_s for k, v in used.items()}
        if "machine" in cores:  # everything else running: other users of a shared machine
            ours = sum(v for k, v in cores.items() if k != "machine")
            cores["others"] = max(0.0, cores["machine"] - ours)
        return cores


# ---------------------------------------------------------------------------- part 1: the tick
@dataclass
class TickCase:
    load: int
    ticks: dict[str, float]
    setpoints: dict[str, float]
    counters: dict[str, Any] | None
    cpu: dict[str, float]
    load_avg: str
    note: str = ""
    slow_log_s: float = 0.0  # every log write and flush of the processes slept this long
    tick_records: int = 0  # tick records in the flight log (all of them, start-up included)


@contextlib.contextmanager
def slow_logs(delay_s: float) -> Iterator[None]:
    """The processes started inside write their logs as if on a slow filesystem: every write
    and flush sleeps `delay_s` (swarmcore.logwriter, SAR_SLOW_LOG_WRITE_S)."""
    if delay_s <= 0.0:
        yield
        return
    before = os.environ.get(SLOW_LOG_ENV)
    os.environ[SLOW_LOG_ENV] = str(delay_s)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(SLOW_LOG_ENV, None)
        else:
            os.environ[SLOW_LOG_ENV] = before


def run_tick_case(load: int, window_s: float, work: Path, slow_log_s: float = 0.0) -> TickCase:
    """One companion + one stub at speed-up 1 for `window_s` wall seconds, with `load` burners,
    their logs on a simulated slow filesystem if `slow_log_s` > 0."""
    out = work / (f"tick_load{load}" + (f"_slow{slow_log_s:g}" if slow_log_s > 0 else ""))
    out.mkdir(parents=True)
    spec = SimulationSpec(drones=1, speedup=1.0, timeout_s=window_s)
    load_avg = loadavg()
    with ProcessGroup(out) as burners, CpuSampler() as sampler:
        for i in range(load):
            burners.start(f"burner{i}", burner_argv(window_s + 300.0))
        with slow_logs(slow_log_s):
            Simulation(spec, out).run()
    records = read_jsonl(out / "logs" / "drone1.jsonl")
    walls = tick_walls(records)
    tick_records = len(walls)
    note = "" if walls else "no tick records"
    if walls:
        walls = [w for w in walls if w >= walls[0] + TICK_SKIP_S]
    cpu = sampler.cores(walls[0], walls[-1]) if len(walls) > 1 else {}
    setpoints = setpoint_stamps(out / "logs" / "drone1.tlog")
    return TickCase(
        load=load,
        ticks=interval_stats(walls, PERIOD_S),
        setpoints=interval_stats(setpoints, PERIOD_S),
        counters=end_counters(records),
        cpu=cpu,
        load_avg=load_avg,
        note=note,
        slow_log_s=slow_log_s,
        tick_records=tick_records,
    )


def tick_table(cases: list[TickCase]) -> str:
    lines = [
        "| log writes | burners | load avg at start | tick median ms | tick p99 ms | tick max ms "
        "| late>1T | cnt late | ticks logged | setpoint rate Hz | setpoint p99 ms "
        "| setpoint max ms | CPU companion | CPU stub | CPU others |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        cnt = "-"
        logged = str(c.tick_records)
        if c.counters and c.counters.get("ticks"):
            cnt = f"{c.counters['late_ticks']}/{c.counters['ticks']}"
            logged = f"{c.tick_records}/{c.counters['ticks']}"
        writes = log_writes(c.slow_log_s)
        lines.append(
            f"| {writes} | {c.load} | {c.load_avg} | {fmt(c.ticks['median_ms'])} "
            f"| {fmt(c.ticks['p99_ms'])} "
            f"| {fmt(c.ticks['max_ms'])} | {pct(c.ticks['late_share'])} | {cnt} | {logged} "
            f"| {fmt(c.setpoints['rate_hz'])} | {fmt(c.setpoints['p99_ms'])} "
            f"| {fmt(c.setpoints['max_ms'])} | {fmt(c.cpu.get('companion', math.nan), 2)} "
            f"| {fmt(c.cpu.get('stub', math.nan), 2)} | {fmt(c.cpu.get('others', math.nan), 2)} |"
            + (f" {c.note}" if c.note else "")
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------- part 2: probes
def probe_argv(
    probe_id: int, listen_port: int, connect: list[str], expect: list[int], until_s: float,
    out: Path, mission: str = PROBE_MISSION, mode: str = "peer",
) -> list[str]:
    argv = [sys.executable, str(Path(__file__).resolve()), "--probe", str(probe_id),
            "--probe-listen", f"tcp/127.0.0.1:{listen_port}", "--probe-until", f"{until_s:.3f}",
            "--probe-out", str(out), "--probe-mission", mission, "--probe-mode", mode,
            "--probe-expect", ",".join(str(e) for e in expect)]
    for endpoint in connect:
        argv += ["--probe-connect", endpoint]
    return argv


async def _probe(args: argparse.Namespace) -> dict[str, Any]:
    from swarmcore.bus import Bus, BusConfig, QueueMode
    from swarmcore.wire import Channel, DroneState, Keys, Phase, WireDecoder, encode

    me = int(args.probe)
    keys = Keys(args.probe_mission)
    decoder = WireDecoder(keys)
    expect = {int(e) for e in args.probe_expect.split(",") if e}
    samples: list[tuple[float, int, float]] = []  # (receive wall, sender, latency)
    first_heard: dict[int, float] = {}
    config = BusConfig(mode=args.probe_mode, listen=[args.probe_listen],
                       connect=list(args.probe_connect or []))
    peers_seen = 0
    cpu0 = time.process_time()
    async with Bus.open(config) as bus:
        sub = bus.subscribe_decoded(
            keys.all_drones(Channel.STATE), lambda s: decoder.decode(s.key, s.payload),
            QueueMode.LATEST, 256,
        )

        async def consume() -> None:
            async for message in sub:
                now = time.time()
                if message.sender == me:
                    continue
                first_heard.setdefault(message.sender, now)
                samples.append((now, message.sender, now - message.t_s))

        async def publish() -> None:
            period_s = 1.0 / PROBE_RATE_HZ
            next_s = time.monotonic()
            seq = 0
            key = keys.drone(me, Channel.STATE)
            while True:
                seq += 1
                state = DroneState(
                    sender=me, seq=seq, t_s=time.time(), x_m=10.0 * me, y_m=5.0, z_m=20.0,
                    yaw_rad=0.1, vx_m_s=1.0, vy_m_s=0.0, vz_m_s=0.0, phase=Phase.PATROL,
                    battery_frac=0.9,
                )
                bus.put(key, encode(state))
                next_s += period_s
                now = time.monotonic()
                if next_s < now:
                    next_s = now
                await asyncio.sleep(next_s - now)

        remaining = max(0.0, args.probe_until - time.time())
        tasks = [asyncio.create_task(consume()), asyncio.create_task(publish())]
        await asyncio.sleep(remaining)
        peers_seen = len(bus.peers())
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        sub.close()
    return {
        "probe": me, "samples": samples, "first_heard": first_heard,
        "all_heard_s": max(first_heard.values()) if expect <= set(first_heard) else None,
        "missing": sorted(expect - set(first_heard)), "zenoh_peers": peers_seen,
        "cpu_s": time.process_time() - cpu0, "drops": dict(decoder.drops),
    }


def probe_main(args: argparse.Namespace) -> int:
    result = asyncio.run(_probe(args))
    Path(args.probe_out).write_text(json.dumps(result))
    return 0


@dataclass
class ProbeResult:
    probes: int
    load: int
    latency: dict[str, float]
    per_probe_missing: list[list[int]] = field(default_factory=list)
    zenoh_peers: list[int] = field(default_factory=list)
    window_s: float = math.nan
    load_avg: str = "?"
    note: str = ""
    others_cores: float = math.nan


def collect_probes(files: list[Path], end_margin_s: float = 1.0) -> tuple[list[float], dict]:
    """Latencies from probe result files, inside the common window: from 1 s after the last
    probe heard its last teammate to `end_margin_s` before the first probe stopped."""
    results = [json.loads(f.read_text()) for f in files if f.exists()]
    info: dict[str, Any] = {"missing": [r["missing"] for r in results],
                            "zenoh_peers": [r["zenoh_peers"] for r in results],
                            "found": len(results), "expected": len(files)}
    heard = [r["all_heard_s"] for r in results]
    if not results or any(h is None for h in heard):
        info["window_s"] = math.nan
        return [], info
    start = max(heard) + 1.0
    ends = [max((s[0] for s in r["samples"]), default=start) for r in results]
    end = min(ends) - end_margin_s
    info["window_s"] = end - start
    info["window"] = (start, end)
    latencies = [lat for r in results for (t, _, lat) in r["samples"] if start <= t <= end]
    return latencies, info


def run_probe_case(probes: int, load: int, measure_s: float, work: Path,
                   startup_s: float = 15.0) -> ProbeResult:
    out = work / f"probe{probes}_load{load}"
    out.mkdir(parents=True)
    ports = free_ports(probes, socket.SOCK_STREAM)
    until = time.time() + startup_s + measure_s
    load_avg = loadavg()
    files = [out / f"probe{i + 1}.json" for i in range(probes)]
    with ProcessGroup(out) as group, CpuSampler() as sampler:
        for i in range(load):
            group.start(f"burner{i}", burner_argv(startup_s + measure_s + 30.0))
        children = []
        for i in range(probes):
            pid = i + 1
            connect = [f"tcp/127.0.0.1:{ports[j]}" for j in range(i)]
            expect = [j + 1 for j in range(probes) if j != i]
            children.append(group.start(
                f"probe{pid}", probe_argv(pid, ports[i], connect, expect, until, files[i])))
        for child in children:
            with_timeout(child.process, max(1.0, until - time.time()) + 20.0)
    latencies, info = collect_probes(files)
    cpu = sampler.cores(*info["window"]) if "window" in info else {}
    note = ""
    if info["found"] < probes:
        note = f"{probes - info['found']} probe(s) wrote no result"
    elif not latencies:
        note = f"not every probe heard every teammate: missing {info['missing']}"
    return ProbeResult(probes, load, latency_stats(latencies), info["missing"],
                       info["zenoh_peers"], info.get("window_s", math.nan), load_avg, note,
                       cpu.get("others", math.nan))


def probe_table(results: list[ProbeResult]) -> str:
    lines = [
        "| probes | burners | load avg at start | window s | samples | median ms | p99 ms "
        "| max ms | CPU others |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.probes} | {r.load} | {r.load_avg} | {fmt(r.window_s, 0)} | {r.latency['n']} "
            f"| {fmt(r.latency['median_ms'], 2)} | {fmt(r.latency['p99_ms'], 2)} "
            f"| {fmt(r.latency['max_ms'], 2)} | {fmt(r.others_cores, 2)} |"
            + (f" {r.note}" if r.note else "")
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------- part 3: logs
@dataclass
class LogLoopCase:
    writer: str  # "thread" (FlightLog, TlogWriter) or "on the loop" (write + flush per record)
    delay_s: float
    ticks: dict[str, float]
    records: int  # tick records asked for
    in_file: int  # tick records found in the file after close
    dropped: int
    close_s: float


async def _log_loop(log_dir: Path, delay_s: float, seconds: float, on_loop: bool) -> LogLoopCase:
    """A 20 Hz asyncio loop that writes what a companion's tick writes (one tick record, four
    MAVLink frames into the tlog) with every file write and flush sleeping `delay_s`."""
    from companion.flightlog import FlightLog
    from companion.vehicle.tlog import TlogWriter
    from swarmcore.logrecords import TickRecord, encode
    from swarmcore.logwriter import open_file, slow_opener

    opener = slow_opener(delay_s) if delay_s > 0 else open_file
    path = log_dir / "drone1.jsonl"
    frame = bytes(range(40))  # a SET_POSITION_TARGET_LOCAL_NED-sized frame
    stamps: list[float] = []
    pose = [1.0, 2.0, 20.0, 0.5]
    sink = opener(path, "ab") if on_loop else None
    log = None if on_loop else FlightLog(path, opener=opener)
    tlog = None if on_loop else TlogWriter(log_dir / "drone1.tlog", opener=opener)
    next_s = time.monotonic()
    end_s = next_s + seconds
    while time.monotonic() < end_s:
        stamps.append(time.time())
        record = TickRecord(t_s=time.monotonic(), phase="patrol", pose=pose, vel=pose[:3],
                            command=pose, neighbours=[[2, 1.0, 2.0, 3.0, 0.1]])
        if sink is not None:  # the old way: each record written and flushed by the tick
            sink.write(encode(record))
            sink.flush()
        elif log is not None and tlog is not None:
            log.append(record)
            for _ in range(4):
                tlog.write_frame(frame, stamps[-1])
        next_s += PERIOD_S
        await asyncio.sleep(max(0.0, next_s - time.monotonic()))
    close_t0 = time.monotonic()
    dropped = 0
    if sink is not None:
        sink.close()
    elif log is not None and tlog is not None:
        log.close()
        tlog.close()
        dropped = log.dropped
    close_s = time.monotonic() - close_t0
    in_file = sum(1 for r in read_jsonl(path) if r.get("kind") == "tick")
    return LogLoopCase("on the loop" if on_loop else "thread", delay_s,
                       interval_stats(stamps, PERIOD_S), len(stamps), in_file, dropped, close_s)


def run_log_loop_cases(delay_s: float, seconds: float, work: Path) -> list[LogLoopCase]:
    cases = []
    for case_delay_s, on_loop, case_s in ((0.0, False, seconds), (delay_s, False, seconds),
                                          (delay_s, True, min(seconds, 10.0))):
        log_dir = work / f"logloop_{'loop' if on_loop else 'thread'}_{case_delay_s:g}"
        log_dir.mkdir(parents=True)
        cases.append(asyncio.run(_log_loop(log_dir, case_delay_s, case_s, on_loop)))
    return cases


def log_loop_table(cases: list[LogLoopCase]) -> str:
    lines = [
        "| log writes | written by | ticks | interval median ms | p99 ms | max ms "
        "| late>1T | records in file | dropped | close s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        writes = log_writes(c.delay_s)
        lines.append(
            f"| {writes} | {c.writer} | {c.records} | {fmt(c.ticks['median_ms'])} "
            f"| {fmt(c.ticks['p99_ms'])} | {fmt(c.ticks['max_ms'])} "
            f"| {pct(c.ticks['late_share'])} | {c.in_file} | {c.dropped} | {fmt(c.close_s, 2)} |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------- command line
def _ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected integers like 0,2,4") from None
    if any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: negative values")
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="bench_agent.py",
        description="Companion tick jitter and setpoint rate under CPU load; zenoh peer-state "
        "latency between processes.",
    )
    p.add_argument("--quick", action="store_true",
                   help="a short run: loads 0,2, 25 s windows, probes 2 and 3 at 0 load, 10 s")
    p.add_argument("--loads", type=_ints, default=None,
                   help="busy burner processes per tick case (default 0,2,4)")
    p.add_argument("--window-s", type=float, default=None, help="wall seconds per tick case")
    p.add_argument("--probes", type=_ints, default=None, help="probe counts (default 2,3)")
    p.add_argument("--probe-loads", type=_ints, default=None, help="burners (default 0,2)")
    p.add_argument("--probe-s", type=float, default=None, help="seconds measured per probe case")
    p.add_argument("--slow-log-loads", type=_ints, default=None,
                   help="burners per tick case with the logs on a slow filesystem (default 0)")
    p.add_argument("--slow-log-s", type=float, default=0.2,
                   help="seconds every log write and flush sleeps in those cases (default 0.2)")
    p.add_argument("--log-loop-s", type=float, default=None,
                   help="seconds per in-process log-writing case (default 30, --quick 10)")
    p.add_argument("--skip-log-loop", action="store_true", help="no in-process log cases")
    p.add_argument("--skip-ticks", action="store_true", help="only the latency part")
    p.add_argument("--skip-probes", action="store_true", help="only the tick part")
    p.add_argument("--skip-auth", action="store_true", help="no authentication-cost part")
    p.add_argument("--auth-only", action="store_true", help="only the authentication cost")
    p.add_argument("--auth-sizes", type=_ints, default=[5, 10, 20, 50],
                   help="swarm sizes for the authentication cost (default 5,10,20,50)")
    p.add_argument("--auth-n", type=int, default=20000,
                   help="checks timed per round (default 20000)")
    p.add_argument("--companion-cpu", type=float, default=0.07,
                   help="cores one companion uses at that size (default 0.07: 20 drones, "
                   "docs/benchmarks.md)")
    p.add_argument("--keep", type=Path, help="keep the runs' logs in this (new) directory")
    # the probe process itself (internal)
    p.add_argument("--probe", type=int, help=argparse.SUPPRESS)
    p.add_argument("--probe-listen", help=argparse.SUPPRESS)
    p.add_argument("--probe-connect", action="append", help=argparse.SUPPRESS)
    p.add_argument("--probe-until", type=float, help=argparse.SUPPRESS)
    p.add_argument("--probe-out", help=argparse.SUPPRESS)
    p.add_argument("--probe-mission", default=PROBE_MISSION, help=argparse.SUPPRESS)
    p.add_argument("--probe-mode", default="peer", help=argparse.SUPPRESS)
    p.add_argument("--probe-expect", default="", help=argparse.SUPPRESS)
    return p


def resolve(args: argparse.Namespace) -> argparse.Namespace:
    """Fill the defaults (full run or --quick)."""
    quick = args.quick
    if args.loads is None:
        args.loads = [0, 2] if quick else [0, 2, 4]
    if args.window_s is None:
        args.window_s = 25.0 if quick else 60.0
    if args.probes is None:
        args.probes = [2, 3]
    if args.probe_loads is None:
        args.probe_loads = [0] if quick else [0, 2]
    if args.probe_s is None:
        args.probe_s = 10.0 if quick else 20.0
    if args.slow_log_loads is None:
        args.slow_log_loads = [0]
    if args.log_loop_s is None:
        args.log_loop_s = 10.0 if quick else 30.0
    if args.window_s <= 5.0 or args.probe_s <= 1.0:
        raise SystemExit("bench_agent.py: --window-s must be > 5 and --probe-s > 1")
    return args


def _best_us(fn: Any, n: int, rounds: int = 5) -> float:
    """The best of `rounds` mean times of `fn()` over `n` calls, in microseconds."""
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def run_auth_cost(sizes: list[int], n: int, companion_cpu: float) -> list[dict[str, Any]]:
    """Tag and check costs per message and their share of a companion's CPU (see Part 4)."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
    from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey

    from swarmcore.nodeauth import NodeAuth, public_hex
    from swarmcore.wire import Channel, DroneState, Keys, Phase, encode

    keys = Keys(PROBE_MISSION)
    rows = []
    for size in sizes:
        private = {node: X25519PrivateKey.generate() for node in range(size + 1)}  # 0 = GS
        public = {node: public_hex(k.public_key()) for node, k in private.items()}
        sender = NodeAuth(private[1], 1, PROBE_MISSION, public)
        receiver = NodeAuth(private[2], 2, PROBE_MISSION, public)
        key = keys.drone(1, Channel.STATE)
        payload = encode(DroneState(
            sender=1, seq=int(time.time() * 1e6), t_s=12.5, x_m=123.4, y_m=-56.7, z_m=20.0,
            yaw_rad=0.3, vx_m_s=4.9, vy_m_s=0.2, vz_m_s=0.0, phase=Phase.PATROL,
            battery_frac=0.8, refused={"unsigned": 3}))
        attachment = sender.tag(key, payload)
        assert receiver.check(1, key, payload, attachment) is None
        ed_key = Ed25519PrivateKey.generate()
        signature = ed_key.sign(payload)
        ed_public = ed_key.public_key()
        tag_us = _best_us(functools.partial(sender.tag, key, payload), max(1, n // size))
        check_us = _best_us(functools.partial(receiver.check, 1, key, payload, attachment), n)
        ed_us = _best_us(functools.partial(ed_public.verify, signature, payload),
                         max(1, n // 10))
        checks_per_s = (size - 1) * PROBE_RATE_HZ
        auth_cores = (checks_per_s * check_us + PROBE_RATE_HZ * tag_us) * 1e-6
        ed_cores = checks_per_s * ed_us * 1e-6
        rows.append({
            "drones": size, "payload_bytes": len(payload), "attachment_bytes": len(attachment),
            "tag_us": tag_us, "check_us": check_us, "ed25519_verify_us": ed_us,
            "checks_per_s": checks_per_s, "auth_cores": auth_cores, "ed25519_cores": ed_cores,
            "share": auth_cores / companion_cpu, "ed25519_share": ed_cores / companion_cpu,
        })
    return rows


MAVLINK_FRAMES_PER_S = 100.0  # a companion's link: 20 setpoints out, ~80 telemetry frames in


def run_mavlink_signing_cost(n: int, companion_cpu: float) -> dict[str, Any]:
    """What checking MAVLink 2 signatures costs a companion (swarmcore.mavlink.signing), on a
    real signed SET_POSITION_TARGET_LOCAL_NED frame."""
    from swarmcore.mavlink import mavlink2
    from swarmcore.mavlink.signing import signature_ok

    key = bytes(range(32))
    codec = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    codec.signing.secret_key = key
    codec.signing.sign_outgoing = True
    codec.signing.timestamp = 1
    message = mavlink2.MAVLink_set_position_target_local_ned_message(
        1000, 1, 1, 8, 0b0000_1100_0111, 0, 0, 0, 4.9, 0.2, 0.0, 0, 0, 0, 0, 0.1)
    frame = bytes(message.pack(codec))
    assert signature_ok(key, frame)
    check_us = _best_us(functools.partial(signature_ok, key, frame), n)
    cores = MAVLINK_FRAMES_PER_S * check_us * 1e-6
    return {"frame_bytes": len(frame), "check_us": check_us, "cores": cores,
            "share": cores / companion_cpu}


def auth_table(rows: list[dict[str, Any]], companion_cpu: float) -> str:
    lines = [
        "| drones | payload B | tags B | tag us | check us | Ed25519 verify us | checks/s | "
        f"auth CPU (share of {companion_cpu:g} cores) | Ed25519 instead (share) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['drones']} | {r['payload_bytes']} | {r['attachment_bytes']} | "
            f"{r['tag_us']:.1f} | {r['check_us']:.2f} | {r['ed25519_verify_us']:.1f} | "
            f"{r['checks_per_s']:g} | {r['auth_cores'] * 1e3:.2f} ms/s ({r['share']:.1%}) | "
            f"{r['ed25519_cores'] * 1e3:.1f} ms/s ({r['ed25519_share']:.1%}) |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.probe is not None:
        return probe_main(args)
    args = resolve(args)
    if args.auth_only:
        args.skip_ticks = args.skip_log_loop = args.skip_probes = True
    print(f"bench_agent: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"{os.cpu_count()} CPUs, load average {loadavg()}", flush=True)
    if args.keep is not None:
        args.keep.mkdir(parents=True)
        work_ctx: Any = None
        work = args.keep
    else:
        work_ctx = tempfile.TemporaryDirectory(prefix="bench_agent_")
        work = Path(work_ctx.name)
    try:
        if not args.skip_ticks:
            cases = []
            for load in args.loads:
                print(f"bench_agent: tick case, {load} burners, {args.window_s:g} s", flush=True)
                cases.append(run_tick_case(load, args.window_s, work))
            for load in args.slow_log_loads:
                print(f"bench_agent: tick case, {load} burners, {args.window_s:g} s, log writes "
                      f"of {args.slow_log_s:g} s", flush=True)
                cases.append(run_tick_case(load, args.window_s, work, args.slow_log_s))
            print("\nControl tick (1 companion + 1 stub, speed-up 1, period 50 ms):\n")
            print(tick_table(cases), flush=True)
        if not args.skip_log_loop:
            print(f"bench_agent: log writing in-process, {args.log_loop_s:g} s per case",
                  flush=True)
            log_cases = run_log_loop_cases(args.slow_log_s, args.log_loop_s, work)
            print("\nLog writing from a 20 Hz asyncio loop (one tick record and four tlog frames "
                  "per tick; this process):\n")
            print(log_loop_table(log_cases), flush=True)
        if not args.skip_probes:
            results = []
            for load in args.probe_loads:
                for probes in args.probes:
                    print(f"bench_agent: latency case, {probes} probes, {load} burners",
                          flush=True)
                    results.append(run_probe_case(probes, load, args.probe_s, work))
            print("\nPeer-state latency (DroneState over swarmcore.bus, 10 Hz per probe, "
                  "full mesh on loopback):\n")
            print(probe_table(results), flush=True)
        if not args.skip_auth:
            print("bench_agent: authentication cost in-process", flush=True)
            rows = run_auth_cost(args.auth_sizes, args.auth_n, args.companion_cpu)
            print("\nTeammates' states tagged and checked (swarmcore.nodeauth), per companion "
                  f"at 10 Hz a drone; this process, best of 5 rounds of {args.auth_n}:\n")
            print(auth_table(rows, args.companion_cpu), flush=True)
            mav = run_mavlink_signing_cost(args.auth_n, args.companion_cpu)
            print(f"\nMAVLink 2 signature check ({mav['frame_bytes']}-byte signed "
                  f"SET_POSITION_TARGET_LOCAL_NED): {mav['check_us']:.2f} us a frame; at "
                  f"{MAVLINK_FRAMES_PER_S:g} frames/s {mav['cores'] * 1e3:.2f} ms/s "
                  f"({mav['share']:.1%} of {args.companion_cpu:g} cores)", flush=True)
    finally:
        if work_ctx is not None:
            work_ctx.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())

