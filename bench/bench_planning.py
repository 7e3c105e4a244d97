"""Planning time and path-length ratio versus area (0.1 to 10 km^2) and drones (3 to 100).

    .venv/bin/python bench/bench_planning.py [--quick]

Prints a Markdown table (the one recorded in docs/benchmarks.md, section "Planning"). Areas are
convex (a square and an irregular convex hexagon of the same area) and one concave area with
holes; time is wall time of `plan_local` (partition, coverage, timing, metrics), best of
`--repeat` runs. The path ratio is the coverage path length (entry legs excluded) over the
lower bound area / lane spacing. Targets: the paper's case under 1 s, 10 km^2 with 100 drones
under 30 s, ratio at most 1.15 on convex areas. Then the energy estimate (the worst drone's
flight time, events allowance and battery share) with each profile in deploy/vehicles/, with and
without `fit_battery="sorties"`.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

from shapely import affinity
from shapely.geometry import Polygon, box

from groundstation.cli import main as cli_main
from groundstation.planning.energy import load_profile
from groundstation.planning.planner import PlanOptions, PlanResult, plan_local
from swarmcore.errors import PlanError
from swarmcore.geodesy import GeoPoint, LocalTangentPlane

ORIGIN = GeoPoint(42.63, 13.29)
VEHICLES = Path(__file__).resolve().parents[1] / "deploy" / "vehicles"


def square(area_m2: float) -> Polygon:
    side = math.sqrt(area_m2)
    return box(-side / 2, -side / 2, side / 2, side / 2)


def hexagon(area_m2: float) -> Polygon:
    """An irregular convex hexagon, scaled to the area."""
    base = Polygon([(0, -1.0), (1.3, -0.6), (1.5, 0.5), (0.4, 1.2), (-1.0, 0.9), (-1.2, -0.4)])
    return affinity.scale(base, *(2 * [math.sqrt(area_m2 / base.area)]), origin=(0, 0))


def concave_with_holes(area_m2: float) -> Polygon:
    """A U-shaped area with two holes, scaled to the area."""
    outer = [(0, 0), (10, 0), (10, 8), (7, 8), (7, 3), (3, 3), (3, 8), (0, 8)]
    holes = [[(1, 1), (2, 1), (2, 2), (1, 2)], [(8, 4), (9, 4), (9, 6), (8, 6)]]
    base = Polygon(outer, holes)
    return affinity.scale(base, *(2 * [math.sqrt(area_m2 / base.area)]), origin=(0, 0))


def run(area: Polygon, n: int, repeat: int, overlap: float = 0.2) -> tuple[float, PlanResult]:
    best = math.inf
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = plan_local(area, [], n, ORIGIN, PlanOptions(side_overlap=overlap))
        best = min(best, time.perf_counter() - t0)
    assert result is not None
    return best, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer cases")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--overlap", type=float, default=0.2, help="side overlap (0.2)")
    parser.add_argument("--no-end-to-end", action="store_true", help="skip the CLI timings")
    args = parser.parse_args()

    print("| area | shape | drones | time (s) | path ratio | covered | max/min region |")
    print("|---|---|---|---|---|---|---|")
    t, r = run(box(0, 0, 600, 100), 3, max(3, args.repeat), args.overlap)
    print(
        f"| 600 m x 100 m (paper) | rectangle | 3 | {t:.3f} | {r.totals.path_ratio:.3f} | "
        f"{100 * r.totals.covered_fraction:.2f} % | {_balance(r):.5f} |"
    )
    areas_km2 = (0.1, 1.0, 10.0) if not args.quick else (0.1, 10.0)
    drones = (3, 10, 30, 100) if not args.quick else (3, 100)
    shapes = {"square": square, "hexagon": hexagon, "U with holes": concave_with_holes}
    for km2 in areas_km2:
        for name, make in shapes.items():
            for n in drones:
                area = make(km2 * 1e6)
                try:
                    t, r = run(area, n, args.repeat, args.overlap)
                except PlanError as exc:
                    why = exc.reason.split(":")[0]
                    print(f"| {km2:g} km² | {name} | {n} | refused: {why} | | | |")
                    continue
                print(
                    f"| {km2:g} km² | {name} | {n} | {t:.2f} | {r.totals.path_ratio:.3f} | "
                    f"{100 * r.totals.covered_fraction:.2f} % | {_balance(r):.5f} |",
                    flush=True,
                )
    energy(args.quick)
    if args.no_end_to_end:
        return
    print()
    print("| end to end (`groundstation plan`, all outputs written) | drones | time (s) |")
    print("|---|---|---|")
    print(f"| paper's case 600 m x 100 m | 3 | {end_to_end(box(0, 0, 600, 100), 3):.2f} |")
    print(f"| 10 km² square | 100 | {end_to_end(square(10e6), 100):.2f} |")


def energy(quick: bool) -> None:
    """The energy estimate of the paper's layout (launch points 15 m south, recruit distance
    1000 m, as `groundstation simulate` plans it) with each shipped vehicle profile, and what
    splitting into sorties costs in planning time."""
    print()
    print("| case | profile | flight | events | battery | fits | sorties | time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    starts = [(100.0, -15.0), (300.0, -15.0), (500.0, -15.0)]
    cases: list[tuple[str, Polygon, int, list[tuple[float, float]] | None, float]] = [
        ("paper, recruit 1000 m", box(0, 0, 600, 100), 3, starts, 1000.0),
        ("paper, recruit 300 m", box(0, 0, 600, 100), 3, starts, 300.0),
    ]
    if not quick:
        cases.append(("10 km² square", square(10e6), 100, None, 300.0))
    for name, area, n, launch, recruit_m in cases:
        for path in sorted(VEHICLES.glob("*.yaml")):
            profile = load_profile(path)
            for fit in ("warn", "sorties"):
                opts = PlanOptions(vehicle=profile, fit_battery=fit, recruit_distance_m=recruit_m)
                t0 = time.perf_counter()
                try:
                    r = plan_local(area, [], n, ORIGIN, opts, launch)
                except PlanError as exc:
                    print(
                        f"| {name} | {profile.name} | | | | {fit}: refused "
                        f"({exc.reason.split(':')[0]}) | | |"
                    )
                    continue
                elapsed = time.perf_counter() - t0
                worst = max(
                    (d.energy for d in r.plan.drones.values() if d.energy is not None),
                    key=lambda e: e.battery_share,
                )
                sorties = max(len(d.sorties) for d in r.plan.drones.values())
                print(
                    f"| {name} | {profile.name} | {worst.flight_time_s:.0f} s | "
                    f"{worst.event_time_s:.0f} s | {100 * worst.battery_share:.0f} % | "
                    f"{'yes' if worst.fits else 'no'} | {fit}: {sorties or 1} | {elapsed:.2f} |",
                    flush=True,
                )


def end_to_end(area: Polygon, n: int) -> float:
    """Wall time of `groundstation plan` (GeoJSON in, every output written) for `area`."""
    plane = LocalTangentPlane(ORIGIN)
    ring = []
    for x, y in area.exterior.coords:
        g = plane.to_geodetic(x, y, 0.0)
        ring.append([g.lon_deg, g.lat_deg])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "area.geojson"
        path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
        t0 = time.perf_counter()
        code = cli_main(
            [
                "plan",
                "--area",
                str(path),
                "--drones",
                str(n),
                "--out",
                str(Path(tmp) / "out"),
                "--quiet",
            ]
        )
        elapsed = time.perf_counter() - t0
    assert code == 0
    return elapsed


def _balance(r: PlanResult) -> float:
    areas = [d.metrics.area_m2 for d in r.drones]
    return max(areas) / min(areas)


if __name__ == "__main__":
    main()
