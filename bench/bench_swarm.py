"""The largest swarm this machine runs in real time, and the fastest speed-up the paper passes at.

    .venv/bin/python bench/bench_swarm.py [--quick] [--window-s 90] [--speedups 10,20,30,40]
                        [--cases 5:mesh,10:mesh,20:mesh,20:router,50:router]

Part 1, swarm size: for each case N:topology, `groundstation.simulate.Simulation` flies N drones
at speed-up 1, every drone a real `companion` and `sim_vehicle_stub` process (the paper's layout,
N sub-regions of 200 m x 100 m), zenoh on loopback either as a full mesh (`mesh`) or with every
companion connected to this process as the zenoh router (`router`). The run is stopped by the
simulation's time limit (`--window-s` plus a start-up allowance of 1.2 s per drone; the mission
need not finish). Two latency probes (bench_agent.py --probe: a DroneState at 10 Hz each, sender
wall time in t_s) join the same zenoh network (connected to this process's session, the router
in `router` cases) while the swarm flies. Measured over the steady window (from 2 s after the
last companion's first tick, and not before every companion that ever saw all its teammates at
once has done so, to the first companion's last tick):
- ticking: companions that wrote tick records / N;
- tick-interval median / p99 / max over every companion (wall_s of consecutive tick records) and
  `late>1T`, the share of intervals over two periods (100 ms at 20 Hz);
- `cnt late`: sum of late_ticks / sum of ticks from the companions' `end` records (whole run,
  start-up included; late by any amount on the vehicle clock);
- tick rate: ticks per wall second per companion in the window (median and minimum);
- setpoints: the largest gap between two SET_POSITION_TARGET_LOCAL_NED in any companion's tlog
  inside the window (PX4 leaves OFFBOARD after 1 s without one), and the median send rate;
  `(k silent)`: k companions sent fewer than two in the window (they never got control of
  their vehicle, e.g. OFFBOARD refused because their neutral stream was too slow);
- teammates fresh: mean over ticks of len(neighbours) / (N - 1) in the tick records (a teammate
  drops out of `neighbours` after 2 s without a state), and the share of ticks that had all;
- peer latency: the probes' DroneState latency (median, p99) through the swarm's network;
- CPU: cores used by the companions, the stubs and this process (router / watcher) from /proc,
  and `others`: the rest of the machine's busy time (/proc/stat), other users of a shared one.
"Real time" here: tick p99 <= 100 ms, no setpoint gap over 500 ms and teammates fresh in at
least 99 % of ticks, every companion ticking and streaming.

Part 2, speed-up: the full paper mission (3 drones, the paper's target) at each speed-up in
turn, `success` and the checks of summary.json (groundstation.report); stops at the first
failure.

Every run is bounded in wall time and stops every process it started, also on failure.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_agent as ba  # bench/ is not a package: imported from this script's folder
import groundstation.simulate as simulate_module
from groundstation.processes import ProcessGroup, free_ports, with_timeout
from groundstation.scenario import SimulationSpec
from groundstation.simulate import Simulation

PERIOD_S = ba.PERIOD_S
STARTUP_PER_DRONE_S = 1.2
STEADY_SKIP_S = 2.0


@dataclass(frozen=True)
class Case:
    drones: int
    topology: str

    @classmethod
    def parse(cls, text: str) -> Case:
        n, _, topology = text.partition(":")
        topology = topology or "mesh"
        try:
            drones = int(n)
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad case {text!r}: expected N[:mesh|router]"
                                             ) from None
        if not 1 <= drones <= 50 or topology not in ("mesh", "router"):
            raise argparse.ArgumentTypeError(f"bad case {text!r}: N 1..50, mesh or router")
        return cls(drones, topology)


def parse_cases(text: str) -> list[Case]:
    return [Case.parse(part) for part in text.split(",") if part.strip()]


@dataclass
class SwarmResult:
    case: Case
    ticking: int = 0
    window_s: float = math.nan
    ticks: dict[str, float] = field(default_factory=dict)
    cnt_late: str = "-"
    rate_median_hz: float = math.nan
    rate_min_hz: float = math.nan
    setpoint_gap_ms: float = math.nan
    silent: int = 0  # ticking companions that sent no setpoint stream in the window
    setpoint_rate_hz: float = math.nan
    fresh_mean: float = math.nan
    fresh_all: float = math.nan
    latency: dict[str, float] = field(default_factory=dict)
    probe_peers: list[int] = field(default_factory=list)
    cpu: dict[str, float] = field(default_factory=dict)
    load_avg: str = "?"
    wall_s: float = math.nan
    note: str = ""

    @property
    def real_time(self) -> bool:
        return (
            self.ticking == self.case.drones
            and self.ticks.get("p99_ms", math.inf) <= 2e3 * PERIOD_S
            and self.setpoint_gap_ms <= 500.0
            and self.silent == 0
            and self.fresh_all >= 0.99
        )


class _PortSpy:
    """Records the ports `Simulation.run` draws (the last TCP one is this process's zenoh
    endpoint, the router in `router` topology), by wrapping free_ports in its module."""

    def __init__(self) -> None:
        self.tcp: list[int] | None = None
        self.ready = threading.Event()
        self._orig = simulate_module.free_ports

    def __enter__(self) -> _PortSpy:
        def spy(count: int, kind: int = socket.SOCK_DGRAM) -> list[int]:
            ports = self._orig(count, kind)
            if kind == socket.SOCK_STREAM:
                self.tcp = ports
                self.ready.set()
            return ports

        simulate_module.free_ports = spy
        return self

    def __exit__(self, *exc: object) -> None:
        simulate_module.free_ports = self._orig


def _run_sim_in_thread(sim: Simulation) -> tuple[threading.Thread, dict[str, Any]]:
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["info"] = sim.run()
        except BaseException as exc:  # reported by the caller
            box["error"] = exc

    thread = threading.Thread(target=target, name="simulation")
    thread.start()
    return thread, box


def run_swarm_case(case: Case, window_s: float, work: Path, read_tlogs: bool = True
                   ) -> SwarmResult:
    out = work / f"swarm{case.drones}_{case.topology}"
    out.mkdir(parents=True)
    timeout_s = window_s + STARTUP_PER_DRONE_S * case.drones
    spec = SimulationSpec(drones=case.drones, speedup=1.0, timeout_s=timeout_s,
                          topology=case.topology)
    result = SwarmResult(case, load_avg=ba.loadavg())
    probe_dir = out / "probes"
    probe_dir.mkdir()
    files = [probe_dir / "probe1.json", probe_dir / "probe2.json"]
    started = time.time()
    with _PortSpy() as spy, ba.CpuSampler(period_s=1.0) as sampler, \
            ProcessGroup(probe_dir) as probes:
        thread, box = _run_sim_in_thread(Simulation(spec, out))
        if spy.ready.wait(timeout=300.0) and spy.tcp:
            gs_port = spy.tcp[-1]
            mission = "benchprobe"
            ports = free_ports(2, socket.SOCK_STREAM)
            until = time.time() + timeout_s + 5.0
            for i in range(2):
                connect = [f"tcp/127.0.0.1:{gs_port}"]
                if case.topology == "mesh":  # as the companions: also to the lower-numbered
                    connect += [f"tcp/127.0.0.1:{p}" for p in ports[:i]]
                probes.start(f"probe{i + 1}", ba.probe_argv(
                    i + 1, ports[i], connect, [2 - i], until, files[i], mission=mission))
        # the simulation ends itself at its time limit, then stops its processes
        thread.join(timeout=timeout_s + 600.0)
        for child in probes.children.values():
            with_timeout(child.process, 30.0)
    result.wall_s = time.time() - started
    if thread.is_alive():
        result.note = "simulation did not return in time"
    if "error" in box:
        result.note = f"simulation failed: {box['error']!r}"
    analyse(result, out, sampler, files, read_tlogs)
    return result


def analyse(result: SwarmResult, out: Path, sampler: ba.CpuSampler | None, probe_files: list[Path],
            read_tlogs: bool) -> None:
    n = result.case.drones
    logs = out / "logs"
    flights = {s: ba.read_jsonl(logs / f"drone{s}.jsonl") for s in range(1, n + 1)}
    walls = {s: ba.tick_walls(r) for s, r in flights.items()}
    walls = {s: w for s, w in walls.items() if len(w) >= 2}
    result.ticking = len(walls)
    counters = [c for c in (ba.end_counters(r) for r in flights.values()) if c]
    if counters:
        ticks = sum(int(c.get("ticks", 0)) for c in counters)
        late = sum(int(c.get("late_ticks", 0)) for c in counters)
        result.cnt_late = f"{late}/{ticks} ({100 * late / ticks:.1f} %)" if ticks else "-"
    if not walls:
        result.note = result.note or "no companion ticked"
        return
    start = max(w[0] for w in walls.values()) + STEADY_SKIP_S
    if n > 1:  # and once every companion that ever saw all its teammates has seen them
        full = [
            next((float(r["wall_s"]) for r in recs if r.get("kind") == "tick"
                  and len(r.get("neighbours") or []) >= n - 1), math.nan)
            for recs in flights.values()
        ]
        start = max([start, *(f for f in full if math.isfinite(f))])
    end = min(w[-1] for w in walls.values())
    result.window_s = end - start
    if result.window_s < 5.0:
        result.note = result.note or f"no steady window ({result.window_s:.1f} s)"
        return
    intervals: list[float] = []
    rates: list[float] = []
    for w in walls.values():
        inside = np.asarray([t for t in w if start <= t <= end])
        if inside.size >= 2:
            intervals.extend(np.diff(inside).tolist())
        rates.append(inside.size / result.window_s)
    if intervals:
        d = np.asarray(intervals)
        result.ticks = {"median_ms": float(np.median(d) * 1e3),
                        "p99_ms": float(np.percentile(d, 99) * 1e3),
                        "max_ms": float(d.max() * 1e3),
                        "late_share": float(np.mean(d > 2 * PERIOD_S))}
    result.rate_median_hz = float(np.median(rates))
    result.rate_min_hz = float(min(rates))
    if n > 1:
        fractions = [
            len(r.get("neighbours") or []) / (n - 1)
            for recs in flights.values() for r in recs
            if r.get("kind") == "tick" and start <= float(r.get("wall_s", 0.0)) <= end
        ]
        if fractions:
            f = np.asarray(fractions)
            result.fresh_mean = float(f.mean())
            result.fresh_all = float(np.mean(f >= 1.0 - 1e-9))
    else:
        result.fresh_mean = result.fresh_all = 1.0
    if read_tlogs:
        gaps: list[float] = []
        sp_rates: list[float] = []
        for s in walls:
            stamps = [t for t in ba.setpoint_stamps(logs / f"drone{s}.tlog") if start <= t <= end]
            if len(stamps) >= 2:
                gaps.append(float(np.max(np.diff(stamps))))
                sp_rates.append((len(stamps) - 1) / (stamps[-1] - stamps[0]))
            else:  # never took control (e.g. OFFBOARD refused), or stopped streaming
                result.silent += 1
        if gaps:
            result.setpoint_gap_ms = max(gaps) * 1e3
        if sp_rates:
            result.setpoint_rate_hz = float(np.median(sp_rates))
    latencies, info = ba.collect_probes(probe_files)
    result.latency = ba.latency_stats(latencies)
    result.probe_peers = list(info.get("zenoh_peers", []))
    if sampler is not None:
        result.cpu = sampler.cores(start, end)


def swarm_table(results: list[SwarmResult]) -> str:
    lines = [
        "| N | zenoh | load avg | ticking | window s | tick median ms | tick p99 ms | tick max ms "
        "| late>1T | cnt late | tick rate Hz med/min | setpoint max gap ms | setpoint Hz "
        "| teammates fresh mean / all | peer latency median / p99 ms | CPU cores comp / stub / "
        "gs / others | real time |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        t = r.ticks
        cpu = r.cpu
        lat = r.latency
        lines.append(
            f"| {r.case.drones} | {r.case.topology} | {r.load_avg} | {r.ticking}/{r.case.drones} "
            f"| {ba.fmt(r.window_s, 0)} | {ba.fmt(t.get('median_ms', math.nan))} "
            f"| {ba.fmt(t.get('p99_ms', math.nan))} | {ba.fmt(t.get('max_ms', math.nan))} "
            f"| {ba.pct(t.get('late_share', math.nan))} | {r.cnt_late} "
            f"| {ba.fmt(r.rate_median_hz)} / {ba.fmt(r.rate_min_hz)} "
            f"| {ba.fmt(r.setpoint_gap_ms, 0)}{f' ({r.silent} silent)' if r.silent else ''} "
            f"| {ba.fmt(r.setpoint_rate_hz)} "
            f"| {ba.pct(r.fresh_mean)} / {ba.pct(r.fresh_all)} "
            f"| {ba.fmt(lat.get('median_ms', math.nan), 2)} / "
            f"{ba.fmt(lat.get('p99_ms', math.nan), 2)} "
            f"| {ba.fmt(cpu.get('companion', math.nan), 2)} / "
            f"{ba.fmt(cpu.get('stub', math.nan), 2)} / {ba.fmt(cpu.get('self', math.nan), 2)} / "
            f"{ba.fmt(cpu.get('others', math.nan), 2)} "
            f"| {'yes' if r.real_time else 'no'} |"
            + (f" {r.note}" if r.note else "")
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------- speed-up
@dataclass
class SpeedupResult:
    speedup: float
    success: bool
    checks: dict[str, bool]
    mission_time_s: float
    wall_s: float
    load_avg: str
    targets: str = ""
    note: str = ""
    others_cores: float = math.nan


def run_speedup(speedup: float, work: Path) -> SpeedupResult:
    from groundstation.report import write_report

    out = work / f"paper_x{speedup:g}"
    out.mkdir(parents=True)
    timeout_s = 1500.0 / speedup + 90.0
    spec = SimulationSpec(drones=3, speedup=speedup, timeout_s=timeout_s)
    load_avg = ba.loadavg()
    started = time.monotonic()
    note = ""
    t0 = time.time()
    try:
        with ba.CpuSampler() as sampler:
            info = Simulation(spec, out).run()
        others = sampler.cores(t0, time.time()).get("others", math.nan)
        summary = write_report(out, info)
    except Exception as exc:  # a failed run is a result here
        return SpeedupResult(speedup, False, {}, math.nan, time.monotonic() - started, load_avg,
                             note=f"failed: {exc!r}")
    wall = time.monotonic() - started
    if wall >= timeout_s:
        note = "time limit reached"
    targets = summary.get("targets") or []
    found = ", ".join(
        f"{t.get('target_id', '?')} identified at {t.get('identified_s')}" for t in targets
    )
    return SpeedupResult(
        speedup, bool(summary.get("success")), dict(summary.get("checks", {})),
        float(summary.get("mission_time_s") or math.nan), wall, load_avg, found, note, others)


def speedup_table(results: list[SpeedupResult]) -> str:
    lines = ["| speed-up | load avg | CPU others | wall s | mission s | success | failed checks "
             "| targets |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        failed = ", ".join(k for k, v in r.checks.items() if not v) or "-"
        lines.append(
            f"| {r.speedup:g} | {r.load_avg} | {ba.fmt(r.others_cores, 2)} | {r.wall_s:.0f} "
            f"| {ba.fmt(r.mission_time_s, 0)} "
            f"| {'yes' if r.success else 'no'} | {failed} | {r.targets or '-'} |"
            + (f" {r.note}" if r.note else "")
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------- command line
def _speedups(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers like 10,20,30") from None
    if any(not 0.1 <= v <= 100 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: speed-ups 0.1 to 100")
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="bench_swarm.py",
        description="Swarm size in real time (companion + stub processes per drone) and the "
        "fastest speed-up at which the paper's scenario passes.",
    )
    p.add_argument("--quick", action="store_true",
                   help="a short run: cases 3:mesh,10:router, 30 s windows, speed-up 10 only")
    p.add_argument("--cases", type=parse_cases, default=None,
                   help="N:topology list (default 5:mesh,10:mesh,20:mesh,20:router,50:router)")
    p.add_argument("--window-s", type=float, default=None,
                   help="wall seconds per swarm case, plus 1.2 s per drone to start (default 90)")
    p.add_argument("--speedups", type=_speedups, default=None,
                   help="paper mission speed-ups, tried in order up to the first failure "
                   "(default 10,20,30,40)")
    p.add_argument("--skip-swarm", action="store_true", help="only the speed-up part")
    p.add_argument("--skip-speedup", action="store_true", help="only the swarm part")
    p.add_argument("--no-tlog", action="store_true", help="do not read the tlogs (faster)")
    p.add_argument("--keep", type=Path, help="keep the runs' logs in this (new) directory")
    return p


def resolve(args: argparse.Namespace) -> argparse.Namespace:
    if args.cases is None:
        args.cases = parse_cases("3:mesh,10:router" if args.quick
                                 else "5:mesh,10:mesh,20:mesh,20:router,50:router")
    if args.window_s is None:
        args.window_s = 30.0 if args.quick else 90.0
    if args.speedups is None:
        args.speedups = [10.0] if args.quick else [10.0, 20.0, 30.0, 40.0]
    if args.window_s < 10.0:
        raise SystemExit("bench_swarm.py: --window-s must be at least 10")
    return args


def main(argv: list[str] | None = None) -> int:
    args = resolve(build_parser().parse_args(argv))
    print(f"bench_swarm: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"{os.cpu_count()} CPUs, load average {ba.loadavg()}", flush=True)
    if args.keep is not None:
        args.keep.mkdir(parents=True)
        work_ctx: Any = None
        work = args.keep
    else:
        work_ctx = tempfile.TemporaryDirectory(prefix="bench_swarm_")
        work = Path(work_ctx.name)
    try:
        if not args.skip_swarm:
            results = []
            for case in args.cases:
                print(f"bench_swarm: {case.drones} drones, {case.topology}, "
                      f"{args.window_s:g} s", flush=True)
                results.append(run_swarm_case(case, args.window_s, work, not args.no_tlog))
                print(swarm_table(results[-1:]).splitlines()[-1], flush=True)
            print("\nSwarm at speed-up 1 (companion + stub process per drone):\n")
            print(swarm_table(results), flush=True)
        if not args.skip_speedup:
            speed: list[SpeedupResult] = []
            for s in args.speedups:
                print(f"bench_swarm: paper mission at speed-up {s:g}", flush=True)
                speed.append(run_speedup(s, work))
                if not speed[-1].success:
                    break
            print("\nThe paper's mission (3 drones) by speed-up, up to the first failure:\n")
            print(speedup_table(speed), flush=True)
            passed = [r.speedup for r in speed if r.success]
            print(f"\nfastest speed-up that passed: {max(passed):g}" if passed
                  else "\nno speed-up tried passed", flush=True)
    finally:
        if work_ctx is not None:
            work_ctx.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
