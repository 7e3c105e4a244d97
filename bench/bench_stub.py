"""How many stub vehicles fit on this machine: CPU per vehicle and the achieved real-time factor.

    python bench/bench_stub.py [--counts 1,10,50] [--speedups 1,20] [--window-s 3]

For each (N, K): starts N `sim_vehicle_stub` processes (PX4 personality, its default stream
rates, each at its own home) sending to one loopback UDP socket, waits until every vehicle has
been heard, then lets them run for a window of wall time and stops them. Reported:
- cpu/vehicle: user+system CPU seconds of each process over the window / window (from /proc),
  the mean over the N vehicles; "cpu total" is the sum (200% = both cores of this machine);
- rtf: simulated seconds per wall second, as each stub reports it at exit (the minimum);
- telemetry: stream messages sent / due in simulated time, as each stub reports it (the
  minimum); below 100% the machine cannot keep up: the clocks keep running (timeouts stay
  right) but the loop falls behind and skips stream messages;
- lateness: the mean of the stubs' mean tick lateness (how late the loop woke, wall ms).
The receiver only checks that every vehicle is up; the window itself reads nothing, so the
bench process takes no CPU from the vehicles while they are measured.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

START_TIMEOUT_S = 90.0
CLK_TCK = os.sysconf("SC_CLK_TCK")
_TIMING = re.compile(
    r"timing: rtf (?P<rtf>[\d.]+) .*\((?P<tele>[\d.]+)%\); (?P<ticks>\d+) ticks, "
    r"lateness mean (?P<late>[\d.]+) ms"
)


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


@dataclass(frozen=True)
class CaseResult:
    vehicles: int
    speedup: float
    cpu_per_vehicle: float
    rtf_min: float
    telemetry_min: float
    lateness_ms: float


def _cpu_s(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


def _header(data: bytes) -> tuple[int, int] | None:
    """(sysid, msgid) of a MAVLink 2 frame, or None."""
    if len(data) < 10 or data[0] != 0xFD:
        return None
    return data[5], data[7] | (data[8] << 8) | (data[9] << 16)


def run_case(vehicles: int, speedup: float, window_s: float, logdir: Path) -> CaseResult:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    procs: list[subprocess.Popen[bytes]] = []
    logs: list[Path] = []
    try:
        for sysid in range(1, vehicles + 1):
            home = f"{42.0 + 0.001 * sysid:.4f},12.0,0"
            log_path = logdir / f"stub_{vehicles}_{speedup:g}_{sysid}.log"
            logs.append(log_path)
            with log_path.open("wb") as log:
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "sim_vehicle_stub", "--sysid", str(sysid), "--link",
                     f"udpout:127.0.0.1:{port}", "--speedup", str(speedup), "--ready-after-s",
                     "0", "--home", home, "--log-level", "INFO"],
                    stdout=subprocess.DEVNULL, stderr=log,
                ))
        heard: set[int] = set()
        deadline = time.monotonic() + START_TIMEOUT_S
        sock.settimeout(0.5)
        while len(heard) < vehicles and time.monotonic() < deadline:
            try:
                data = sock.recv(2048)
            except TimeoutError:
                continue
            head = _header(data)
            if head is not None:
                heard.add(head[0])
        if len(heard) < vehicles:
            raise RuntimeError(f"only {len(heard)} of {vehicles} vehicles started")
        cpu0 = {p.pid: _cpu_s(p.pid) for p in procs}
        start = time.monotonic()
        time.sleep(window_s)  # the measurement window: the vehicles run, nothing is read
        elapsed_s = time.monotonic() - start
        cpu = [(_cpu_s(p.pid) - cpu0[p.pid]) / elapsed_s for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        sock.close()
    reports = []
    for log_path in logs:
        match = _TIMING.search(log_path.read_text(errors="replace"))
        if match is None:
            raise RuntimeError(f"no timing report in {log_path}")
        reports.append(match)
    return CaseResult(
        vehicles, speedup, sum(cpu) / len(cpu),
        min(float(m["rtf"]) for m in reports),
        min(float(m["tele"]) for m in reports) / 100.0,
        sum(float(m["late"]) for m in reports) / len(reports),
    )


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 1,10,50, got {text!r}") from None
    if not values or any(not 1 <= v <= 200 for v in values):
        raise argparse.ArgumentTypeError("each count must be in 1..200")
    return values


def _float_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers like 1,20, got {text!r}") from None
    if not values or any(not 0 < v <= 100 for v in values):
        raise argparse.ArgumentTypeError("each speed-up must be in (0, 100]")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = _OneLineParser(prog="bench_stub", description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=_int_list, default=[1, 10, 50])
    parser.add_argument("--speedups", type=_float_list, default=[1.0, 20.0])
    parser.add_argument("--window-s", type=float, default=3.0)
    args = parser.parse_args(argv)
    if not 0.5 <= args.window_s <= 30:
        parser.error("--window-s must be in [0.5, 30]")
    print(f"# bench_stub on {os.cpu_count()} CPUs, window {args.window_s:g} s per case")
    print(f"{'vehicles':>8} {'speedup':>7} {'cpu/vehicle':>11} {'cpu total':>9} "
          f"{'rtf(min)':>8} {'telemetry':>9} {'late ms':>7}")
    with tempfile.TemporaryDirectory(prefix="bench_stub_") as tmp:
        for vehicles in args.counts:
            for speedup in args.speedups:
                try:
                    r = run_case(vehicles, speedup, args.window_s, Path(tmp))
                except RuntimeError as exc:
                    print(f"{vehicles:>8} {speedup:>7g} failed: {exc}", flush=True)
                    continue
                print(f"{r.vehicles:>8} {r.speedup:>7g} {100 * r.cpu_per_vehicle:>10.1f}% "
                      f"{100 * r.cpu_per_vehicle * r.vehicles:>8.0f}% {r.rtf_min:>8.2f} "
                      f"{100 * r.telemetry_min:>8.1f}% {r.lateness_ms:>7.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
