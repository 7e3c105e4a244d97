"""Flight quality of the paper's mission: the recruits' approach to the ring, Phase 3, patrol
tracking, on the stub's PX4 and ArduPilot personalities.

    python bench/bench_flight_quality.py [--autopilots px4,ardupilot] [--out DIR]
    python bench/bench_flight_quality.py --runs RUN [RUN ...]     # figures of existing runs

For each autopilot: `groundstation simulate --autopilot A --out DIR/A` (the paper's layout,
speed-up 5, about 2 minutes of wall time each), then the `flight_quality` section of its
report (definitions in groundstation/flightquality.py) as Markdown tables: per recruit its
approach leg (time, path length / straight line, sideways oscillation peak to peak, furthest
excursion outside the area); Phase 3 (ring formed - confirmation); per drone the patrol
tracking error (truth vs the plan's reference, median / p95 / max).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from groundstation.flightquality import flight_quality
from groundstation.runlogs import RunLogs

SIMULATE_TIMEOUT_S = 900.0


def simulate(autopilot: str, out: Path) -> Path:
    run = out / autopilot
    cmd = [sys.executable, "-m", "groundstation.cli", "simulate", "--autopilot", autopilot,
           "--out", str(run), "--force"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=SIMULATE_TIMEOUT_S,
                          check=False)
    if done.returncode not in (0, 1):  # 1: the mission ran but a check failed; still measured
        raise SystemExit(f"simulate --autopilot {autopilot} failed ({done.returncode}): "
                         f"{done.stderr.strip().splitlines()[-1:]}")
    return run


def tables(name: str, section: dict[str, Any]) -> str:
    lines = [
        f"### {name}",
        "",
        f"Phase 3 (ring formed - confirmed): **{section['phase3_duration_s']} s** "
        f"(confirmed {section['confirmed_s']} s, ring formed {section['ring_formed_s']} s)",
        "",
        "| recruit | approach s | path m | path / straight | sideways p-p m | outside area m |",
        "|---|---|---|---|---|---|",
    ]
    for sysid, leg in section["approach"].items():
        lines.append(
            f"| {sysid} | {leg['duration_s']:.1f} | {leg['path_m']:.1f} | {leg['path_ratio']:.3f}"
            f" | {leg['oscillation_pp_m']:.2f} | {leg['max_outside_area_m']:.1f} |"
        )
    lines += ["", "| drone | patrol error median m | p95 m | max m |", "|---|---|---|---|"]
    for sysid, e in section["patrol_tracking_error_m"].items():
        if e is None:
            lines.append(f"| {sysid} | - | - | - |")
        else:
            lines.append(f"| {sysid} | {e['median']:.2f} | {e['p95']:.2f} | {e['max']:.2f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--autopilots", default="px4,ardupilot")
    parser.add_argument("--out", type=Path, help="where the runs go (default: a temporary dir)")
    parser.add_argument("--runs", type=Path, nargs="+", help="report existing run directories")
    args = parser.parse_args()
    if args.runs:
        runs = [(str(run), run) for run in args.runs]
    else:
        out = args.out or Path(tempfile.mkdtemp(prefix="bench-fq-"))
        runs = [(a, simulate(a, out)) for a in args.autopilots.split(",")]
    for name, run in runs:
        print(tables(name, flight_quality(RunLogs(run))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
