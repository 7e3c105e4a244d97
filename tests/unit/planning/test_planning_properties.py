"""Property tests over random areas, with and without holes and no-fly zones.

For every area: regions pairwise disjoint, their union the flyable area, equal within 1 %, each
one connected; at least 99.5 % of each region inside the camera footprint along the path
(checked here independently of the planner, from poses sampled along the trajectory); no part
of any path inside a hole or a no-fly zone; every trajectory continuous with bounded speed, back
at its start point at the end, and inside the keep-in with its margin.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from shapely import union_all
from shapely.geometry import Point, Polygon

from groundstation.planning.partition import compactness
from groundstation.planning.planner import PlanOptions, PlanResult, plan_local
from swarmcore.errors import PlanError
from swarmcore.geodesy import GeoPoint

from .helpers import in_interior_length, max_step_speed, path_line, sampled_footprint

ORIGIN = GeoPoint(42.63, 13.29)
SETTINGS = settings(
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],  # shrinking a plan takes minutes
)


@st.composite
def star_polygons(draw: st.DrawFn, r_min_m: float = 180.0, r_max_m: float = 420.0) -> Polygon:
    """Irregular, often concave, simple polygons: random radii at sorted random angles."""
    n = draw(st.integers(5, 13))
    gaps = draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n))
    total = sum(gaps)
    angles = list(itertools.accumulate(2 * math.pi * g / total for g in gaps))
    radii = draw(st.lists(st.floats(r_min_m, r_max_m), min_size=n, max_size=n))
    poly = Polygon([(r * math.cos(a), r * math.sin(a)) for r, a in zip(radii, angles, strict=True)])
    assume(poly.is_valid)
    return poly


@st.composite
def holes_in(draw: st.DrawFn, outer: Polygon, max_holes: int) -> list[Polygon]:
    holes: list[Polygon] = []
    for _ in range(draw(st.integers(0, max_holes))):
        cx = draw(st.floats(-200.0, 200.0))
        cy = draw(st.floats(-200.0, 200.0))
        r = draw(st.floats(15.0, 50.0))
        k = draw(st.integers(4, 8))
        hole = Polygon(
            [
                (cx + r * math.cos(2 * math.pi * i / k), cy + r * math.sin(2 * math.pi * i / k))
                for i in range(k)
            ]
        )
        if outer.contains(hole.buffer(15.0)) and all(hole.distance(h) > 15.0 for h in holes):
            holes.append(hole)
    return holes


def _plan(area: Polygon, no_fly: list[Polygon], n: int, starts: bool) -> PlanResult:
    start_pts = None
    if starts:
        minx, miny, maxx, _ = area.bounds
        start_pts = [(minx + (maxx - minx) * (i + 0.5) / n, miny - 30.0) for i in range(n)]
    try:
        return plan_local(area, no_fly, n, ORIGIN, PlanOptions(), start_pts)
    except PlanError as exc:
        # A no-fly zone drawn across a narrow neck may split the area: refused by design.
        # The test's own start points may fall in a no-fly disc.
        assume(not any(m in str(exc) for m in ("separate parts", "walls", "inside a no-fly")))
        raise


def _check(result: PlanResult, flyable: Polygon, blocked: list[Polygon]) -> None:
    regions = [d.region for d in result.drones]
    total = flyable.area
    # Disjoint, union = area, balanced, connected.
    # Overlays on the plan's 0.1 mm grid (plain floating-point overlays of polygons that share
    # cut edges are not robust in GEOS), and, independently, by sampling points: every point of
    # the flyable area is in exactly one region, no point outside it in any.
    for a, b in itertools.combinations(regions, 2):
        assert shapely.intersection(a, b, grid_size=1e-4).area <= 1e-6 * total
    assert sum(r.area for r in regions) == pytest.approx(total, rel=1e-6)
    union = union_all(regions, grid_size=1e-4)
    assert shapely.symmetric_difference(union, flyable, grid_size=1e-4).area <= 1e-5 * total
    minx, miny, maxx, maxy = flyable.bounds
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(minx, maxx, 20_000), rng.uniform(miny, maxy, 20_000)
    count = sum(shapely.contains_xy(r, xs, ys).astype(int) for r in regions)
    # Regions are snapped to the 0.1 mm grid: points within 1 mm of the flyable area's edge
    # (where a snapped region may end a few micrometres short of it) are not judged.
    inside = shapely.contains_xy(flyable.buffer(-1e-3), xs, ys)
    outside = ~shapely.contains_xy(flyable.buffer(1e-3), xs, ys)
    assert np.all(count[inside] == 1) and np.all(count[outside] == 0)
    areas = [r.area for r in regions]
    assert max(areas) / min(areas) - 1.0 <= 0.01
    for r in regions:
        assert isinstance(r, Polygon) and r.is_valid
        assert compactness(r) > 0.2  # no slivers (a 1:10 rectangle is 0.26)
    params = result.plan.parameters
    for d in result.drones:
        traj = result.plan.drones[d.sysid].trajectory
        # Coverage, from sampled poses (independent of the planner's own metric).
        seen = sampled_footprint(traj, params.swath_m, params.swath_m, 2.0)
        assert d.region.intersection(seen).area / d.region.area >= 0.995
        assert d.metrics.covered_fraction >= 0.995
        # No lane, connection or entry inside a hole or a no-fly zone.
        assert in_interior_length(path_line(traj), blocked) == 0.0
        # Continuous, speed bounded by the cruise speed.
        step, rate = max_step_speed(traj, 0.1)
        # Knots are rounded to 0.1 mm and 0.1 ms: the speed may exceed cruise by that much.
        assert rate <= params.cruise_speed_m_s * 1.001
        assert step <= params.cruise_speed_m_s * 1.001
        assert traj.sample(traj.start_time_s)[0][:2] == pytest.approx(d.start, abs=1e-3)
        # Back at the launch point at the end (if any); the keep-in holds every knot and the
        # launch point with the margin (20 m less the buffer's polygon chords).
        if d.return_leg:  # planned with launch points
            assert traj.sample(traj.end_time_s)[0][:2] == pytest.approx(d.start, abs=1e-3)
        clearance = [result.plan.keep_in_clearance_m(k[1], k[2]) for k in traj.knots]
        assert min(clearance) >= 19.0


@pytest.mark.slow
@SETTINGS
@given(area=star_polygons(), n=st.integers(2, 6), starts=st.booleans())
def test_random_areas_without_holes(area: Polygon, n: int, starts: bool) -> None:
    result = _plan(area, [], n, starts)
    _check(result, area, [])


@pytest.mark.slow
@SETTINGS
@given(data=st.data(), n=st.integers(2, 5), starts=st.booleans())
def test_random_areas_with_holes_and_no_fly_zones(
    data: st.DataObject, n: int, starts: bool
) -> None:
    outer = data.draw(star_polygons(220.0, 420.0))
    holes = data.draw(holes_in(outer, 2))
    area = Polygon(outer.exterior.coords, [h.exterior.coords for h in holes])
    no_fly: list[Polygon] = []
    if data.draw(st.booleans()):  # a no-fly disc, possibly across the boundary
        c = data.draw(st.sampled_from(list(outer.exterior.coords)[:-1]))
        no_fly.append(Point(c).buffer(data.draw(st.floats(30.0, 80.0)), 8))
    flyable = area.difference(no_fly[0]) if no_fly else area
    assume(isinstance(flyable, Polygon))
    result = _plan(area, no_fly, n, starts)
    _check(result, flyable, [*holes, *no_fly])
