"""Boustrophedon coverage path of one region (the paper's eq. 3, before time is added).

1. Sweep direction: lanes parallel to an edge of the region's convex hull; each candidate
   direction (the hull's edges, the narrowest first, and the frame axes) is tried and the one
   with the fewest lane segments, hence the fewest turns, is kept.
2. Lanes: across the sweep the region is `height` wide; lanes are `ceil((height - swath) /
   spacing) + 1` evenly spaced lines, the outer ones half a swath inside the edges, so adjacent
   footprints overlap by at least the requested side overlap. Each line is intersected with the
   region (whose holes are the no-fly zones), so a lane never enters a hole; a lane's ends are
   pulled in by the footprint's along-track reach where the region's strip around the lane
   allows (the camera still sees to the edge).
3. Order: from the lane end nearest the start point, each next lane is the one whose end is
   nearest (on a convex region this is exactly the boustrophedon), flown from that end.
4. Connections between lanes, and the entry from the start point, are shortest paths inside the
   region (or, for the entry, inside the free space outside the no-fly zones).
5. A last pass looks for any part of the region the footprint missed (a concave corner, a
   narrow neck) and adds a short lane through it.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiLineString, Polygon, box
from shapely.geometry.base import BaseGeometry

from groundstation.planning.camera import Footprint
from groundstation.planning.partition import polygons_of
from groundstation.planning.routing import Point, Router

logger = logging.getLogger(__name__)

_MAX_SWEEP_CANDIDATES = 8
_FIXUP_PASSES = 3
# Uncovered parts smaller than this share of the region (or 1 m^2) are left alone.
_FIXUP_MIN_FRACTION = 2e-4
_OR_OPT_PASSES = 50
_OR_OPT_MAX_LANES = 150


@dataclass(frozen=True, slots=True)
class Lane:
    a: Point
    b: Point


@dataclass(frozen=True, slots=True)
class CoveragePath:
    waypoints: list[Point]
    """The whole path: start point (if any), entry, lanes and connections."""
    entry_vertices: int
    """How many of the first waypoints belong to the entry leg (0 without a start point)."""
    sweep_angle_rad: float
    lanes: list[Lane]


def _segments(geom: BaseGeometry) -> list[tuple[Point, Point]]:
    out: list[tuple[Point, Point]] = []
    if isinstance(geom, LineString):
        if geom.length > 0:
            c = list(geom.coords)
            out.append(((c[0][0], c[0][1]), (c[-1][0], c[-1][1])))
    elif isinstance(geom, MultiLineString) or hasattr(geom, "geoms"):
        for g in geom.geoms:
            out.extend(_segments(g))
    return out


def _lane_ys(miny: float, maxy: float, swath_m: float, spacing_m: float) -> list[float]:
    height = maxy - miny
    n = math.ceil((height - swath_m) / spacing_m - 1e-9) + 1
    if height <= swath_m or n <= 1:  # one lane (also a height a rounding error over the swath)
        return [0.5 * (miny + maxy)]
    step = (height - swath_m) / (n - 1)
    return [miny + 0.5 * swath_m + i * step for i in range(n)]


def _lanes_rotated(
    rot: Polygon, fp: Footprint, spacing_m: float
) -> list[tuple[float, float, float]]:
    """Lanes (y, x0, x1) of a region rotated so lanes run along x."""
    minx, miny, maxx, maxy = rot.bounds
    ys = _lane_ys(miny, maxy, fp.swath_m, spacing_m)
    reach = fp.end_reach_m
    lanes: list[tuple[float, float, float]] = []
    for i, y in enumerate(ys):
        lo = miny - 1.0 if i == 0 else 0.5 * (ys[i - 1] + y)
        hi = maxy + 1.0 if i == len(ys) - 1 else 0.5 * (y + ys[i + 1])
        strips = polygons_of(rot.intersection(box(minx - 1.0, lo, maxx + 1.0, hi)))
        chords = _segments(rot.intersection(LineString([(minx - 1.0, y), (maxx + 1.0, y)])))
        for (ax, _), (bx, _) in chords:
            x0, x1 = min(ax, bx), max(ax, bx)
            mid = shapely.points((0.5 * (x0 + x1), y))
            comp = next((s for s in strips if s.buffer(1e-6).covers(mid)), None)
            if comp is not None and reach > 0.0:
                cminx, _, cmaxx, _ = comp.bounds
                nx0, nx1 = max(x0, cminx + reach), min(x1, cmaxx - reach)
                if nx0 > nx1:  # a short strip: one short lane at its middle, inside the chord
                    centre = min(max(0.5 * (cminx + cmaxx), x0), x1)
                    nx0 = nx1 = centre
                x0, x1 = nx0, nx1
            lanes.append((y, x0, x1))
    return lanes


def _hull_directions(poly: Polygon) -> list[float]:
    hull = poly.convex_hull
    if not isinstance(hull, Polygon):
        return [0.0]
    pts = np.asarray(hull.exterior.coords)
    cands: list[tuple[float, float]] = []
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        if math.hypot(x1 - x0, y1 - y0) < 1e-9:
            continue
        ang = math.atan2(y1 - y0, x1 - x0) % math.pi
        ux, uy = -math.sin(ang), math.cos(ang)
        proj = pts[:, 0] * ux + pts[:, 1] * uy
        cands.append((float(proj.max() - proj.min()), ang))
    cands.sort()
    out: list[float] = []
    for _, ang in cands:
        if all(abs(math.remainder(ang - a, math.pi)) > math.radians(1.0) for a in out):
            out.append(ang)
        if len(out) >= _MAX_SWEEP_CANDIDATES:
            break
    for ang in (0.0, math.pi / 2):
        if all(abs(math.remainder(ang - a, math.pi)) > math.radians(1.0) for a in out):
            out.append(ang)
    return out


def _lanes_at(region: Polygon, angle_rad: float, fp: Footprint, spacing_m: float) -> list[Lane]:
    rot = affinity.rotate(region, -angle_rad, origin=(0.0, 0.0), use_radians=True)
    assert isinstance(rot, Polygon)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return [
        Lane((x0 * c - y * s, x0 * s + y * c), (x1 * c - y * s, x1 * s + y * c))
        for y, x0, x1 in _lanes_rotated(rot, fp, spacing_m)
    ]


def choose_sweep(region: Polygon, fp: Footprint, spacing_m: float) -> tuple[float, list[Lane]]:
    """The sweep direction with the fewest lane segments (ties: the shorter total), its lanes."""
    best: tuple[int, float, float, list[Lane]] | None = None
    for ang in _hull_directions(region):
        lanes = _lanes_at(region, ang, fp, spacing_m)
        length = sum(math.dist(ln.a, ln.b) for ln in lanes)
        key = (len(lanes), length)
        if best is None or key < best[:2]:
            best = (len(lanes), length, ang, lanes)
    assert best is not None
    return best[2], best[3]


def _greedy(ends: np.ndarray, start: Point | None) -> list[tuple[int, int]]:
    """Nearest-end order: (lane, entry end) pairs, from the boustrophedon corner nearest start."""
    n = len(ends)
    todo = np.ones(n, dtype=bool)
    if start is None:
        i, e = 0, 0
    else:
        cands = [(math.dist(start, tuple(ends[k, f])), k, f) for k in {0, n - 1} for f in (0, 1)]
        _, i, e = min(cands)
    tour: list[tuple[int, int]] = []
    while True:
        todo[i] = False
        tour.append((i, e))
        if not todo.any():
            return tour
        d = np.linalg.norm(ends - ends[i, 1 - e], axis=2)
        d[~todo] = np.inf
        i, e = divmod(int(np.argmin(d)), 2)


def _tour_cost(tour: list[tuple[int, int]], ends: np.ndarray, start: Point | None) -> float:
    cost = 0.0 if start is None else math.dist(start, tuple(ends[tour[0][0], tour[0][1]]))
    for (i, e), (j, f) in itertools.pairwise(tour):
        cost += float(np.hypot(*(ends[i, 1 - e] - ends[j, f])))
    return cost


def _or_opt(
    tour: list[tuple[int, int]], ends: np.ndarray, start: Point | None, max_run: int = 8
) -> list[tuple[int, int]]:
    """Improve a lane order by moving runs of lanes, possibly reversed, elsewhere (Or-opt).

    A run's own connections are the same flown either way, so a move's gain is computed from
    the connections at its two ends only.
    """
    n = len(tour)

    def entry(t: tuple[int, int]) -> np.ndarray:
        return ends[t[0], t[1]]

    def exit_(t: tuple[int, int]) -> np.ndarray:
        return ends[t[0], 1 - t[1]]

    for _ in range(_OR_OPT_PASSES):
        best_delta, best_tour = -1e-6, None
        for run in range(1, min(max_run, n - 1) + 1):
            for s0 in range(n - run + 1):
                seg = tour[s0 : s0 + run]
                rest = tour[:s0] + tour[s0 + run :]
                prev_exit = exit_(tour[s0 - 1]) if s0 else None
                nxt = tour[s0 + run] if s0 + run < n else None
                removed = _link(prev_exit, entry(seg[0]), start) + (
                    _d(exit_(seg[-1]), entry(nxt)) if nxt is not None else 0.0
                )
                removed -= _link(prev_exit, entry(nxt), start) if nxt is not None else 0.0
                # Insertion slots p = 0..len(rest): between rest[p-1] (or the start) and rest[p].
                m = len(rest)
                u_exit = np.array([exit_(t) for t in rest])  # exit of rest[p-1] for slot p
                v_entry = np.array([entry(t) for t in rest])  # entry of rest[p] for slot p
                for flip, piece in enumerate((seg, [(i, 1 - e) for i, e in reversed(seg)])):
                    first, last = entry(piece[0]), exit_(piece[-1])
                    add = np.empty(m + 1)
                    # slot 0: after the start
                    add[0] = _link(None, first, start) + (
                        _d(last, v_entry[0]) - _link(None, v_entry[0], start) if m else 0.0
                    )
                    if m:
                        to_first = np.hypot(*(u_exit - first).T)
                        add[1:] = to_first
                        add[1:m] += np.hypot(*(v_entry[1:] - last).T) - np.hypot(
                            *(v_entry[1:] - u_exit[:-1]).T
                        )
                    if not flip:
                        add[s0] = np.inf  # putting it back where it was
                    p = int(np.argmin(add))
                    delta = float(add[p]) - removed
                    if delta < best_delta:
                        best_delta, best_tour = delta, rest[:p] + piece + rest[p:]
        if best_tour is None:
            break
        tour = best_tour
    return tour


def _d(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.hypot(*(a - b)))


def _link(prev_exit: np.ndarray | None, to: np.ndarray, start: Point | None) -> float:
    """Cost of a connection; from the start point when there is no previous lane."""
    if prev_exit is not None:
        return _d(prev_exit, to)
    return 0.0 if start is None else _d(np.asarray(start, dtype=float), to)


def _order(lanes: list[Lane], start: Point | None) -> list[tuple[Point, Point]]:
    """Lane order and direction: nearest-end greedy, then Or-opt on the connection length."""
    if not lanes:
        return []
    ends = np.array([[ln.a, ln.b] for ln in lanes], dtype=float)  # (n, 2 ends, 2)
    tour = _greedy(ends, start)
    if len(tour) <= _OR_OPT_MAX_LANES:
        tour = _or_opt(tour, ends, start)
    out: list[tuple[Point, Point]] = []
    for i, e in tour:
        a, b = ends[i, e], ends[i, 1 - e]
        out.append(((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))
    return out


def _dedupe(points: list[Point]) -> list[Point]:
    out: list[Point] = []
    for p in points:
        if not out or math.dist(out[-1], p) > 1e-6:
            out.append(p)
    return out


def _assemble(
    ordered: list[tuple[Point, Point]], router: Router, start: Point | None, entry: Router | None
) -> tuple[list[Point], int]:
    pts: list[Point] = []
    entry_vertices = 0
    if start is not None and ordered:
        leg = entry.path(start, ordered[0][0]) if entry else [start, ordered[0][0]]
        pts.extend(leg[:-1])
        entry_vertices = len(_dedupe(leg)) if math.dist(start, ordered[0][0]) > 1e-6 else 0
    for k, (a, b) in enumerate(ordered):
        if k:
            pts.extend(router.path(pts[-1], a)[1:-1])
        pts.extend([a, b])
    return _dedupe(pts), entry_vertices


def swept_area(waypoints: list[Point], fp: Footprint) -> BaseGeometry:
    """Union of the conservative footprint rectangles swept along each leg of the path."""
    pts = np.asarray(waypoints, dtype=float)
    if len(pts) == 1:
        x, y = pts[0]
        half = 0.5 * fp.swath_m
        return box(x - half, y - half, x + half, y + half)
    p0, p1 = pts[:-1], pts[1:]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    keep = length > 1e-9
    p0, p1, d, length = p0[keep], p1[keep], d[keep], length[keep]
    u = d / length[:, None]
    n = np.stack([-u[:, 1], u[:, 0]], axis=1) * (0.5 * fp.swath_m)
    back = p0 - u * fp.back_m
    front = p1 + u * fp.front_m
    rings = np.stack([back - n, front - n, front + n, back + n], axis=1)
    return shapely.union_all(shapely.polygons(rings))


def plan_coverage(
    region: Polygon,
    fp: Footprint,
    spacing_m: float,
    start: Point | None,
    entry_router: Router | None = None,
) -> CoveragePath:
    """The coverage path of `region` (see the module docstring)."""
    angle, lanes = choose_sweep(region, fp, spacing_m)
    router = Router(region)
    ordered = _order(lanes, start)
    pts, entry_n = _assemble(ordered, router, start, entry_router)
    area = float(region.area)
    for _ in range(_FIXUP_PASSES):
        missed = polygons_of(
            region.difference(swept_area(pts, fp)), max(1.0, _FIXUP_MIN_FRACTION * area)
        )
        if not missed:
            break
        extra = [_fixup_lane(region, piece, angle) for piece in missed]
        lanes = lanes + [ln for ln in extra if ln is not None]
        ordered = _order(lanes, start)
        pts, entry_n = _assemble(ordered, router, start, entry_router)
    return CoveragePath(pts, entry_n, angle, lanes)


def _fixup_lane(region: Polygon, piece: Polygon, angle_rad: float) -> Lane | None:
    """A lane along the sweep direction through a missed piece, inside the region."""
    p = piece.representative_point()
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    far = 1e6
    line = LineString([(p.x - far * c, p.y - far * s), (p.x + far * c, p.y + far * s)])
    target = piece.buffer(1e-6)
    best: tuple[float, Lane] | None = None
    for a, b in _segments(region.intersection(line)):
        seg = LineString([a, b])
        hit = seg.intersection(target)
        if hit.is_empty or hit.length <= 0:
            continue
        sub = _segments(hit)
        if not sub:
            continue
        xs = [pt for pair in sub for pt in pair]
        proj = [(q[0] * c + q[1] * s, q) for q in xs]
        lo, hi = min(proj)[1], max(proj)[1]
        lane = Lane(lo, hi)
        if best is None or hit.length > best[0]:
            best = (float(hit.length), lane)
    return best[1] if best else None
