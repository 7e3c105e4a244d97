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
    if height <= swath_m:
        return [0.5 * (miny + maxy)]
    n = math.ceil((height - swath_m) / spacing_m - 1e-9) + 1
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


def _order(lanes: list[Lane], start: Point | None) -> list[tuple[Point, Point]]:
    """Greedy nearest-end ordering; each lane is flown from the end it is entered at."""
    if not lanes:
        return []
    ends = np.array([[ln.a, ln.b] for ln in lanes], dtype=float)  # (n, 2 ends, 2)
    todo = np.ones(len(lanes), dtype=bool)
    if start is None:
        first, end = 0, 0
    else:
        # Enter at an end of the first or the last lane (a corner of the boustrophedon).
        cands = [
            (math.dist(start, tuple(ends[i, e])), i, e) for i in {0, len(lanes) - 1} for e in (0, 1)
        ]
        _, first, end = min(cands)
    out: list[tuple[Point, Point]] = []
    i, e = first, end
    while True:
        todo[i] = False
        a, b = tuple(ends[i, e]), tuple(ends[i, 1 - e])
        out.append(((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))
        if not todo.any():
            break
        d = np.linalg.norm(ends - np.asarray(b), axis=2)
        d[~todo] = np.inf
        flat = int(np.argmin(d))
        i, e = divmod(flat, 2)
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
