"""Equal-area partition of the flyable area into one connected, compact region per drone.

Recursive bisection by straight cuts (the paper's eqs. 1-2): a polygon for n drones is cut by a
line into a part for k drones and a part for n - k, the cut's position found by root finding on
the area so that the first part holds exactly k / n of it. The cut direction is first taken
across the polygon's long axis (from its minimum rotated rectangle), which keeps the parts compact
(a 600 m x 100 m strip for three drones gives three 200 m x 100 m cells). When that cut would
leave a part in pieces (a concave area, a hole), other directions and other k are tried, and the
most compact split with both parts connected wins. Every cut is an exact polygon intersection,
so the regions are pairwise disjoint (they share only boundary lines) and their union is the
area (to floating-point rounding).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import shapely
from scipy.optimize import brentq
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from swarmcore.errors import PlanError

logger = logging.getLogger(__name__)

# Parts smaller than this share of the polygon are numerical dust from a cut, not a piece.
_DUST_FRACTION = 1e-9
# A split whose parts are both at least this compact (4 pi A / P^2) is taken without searching.
_GOOD_COMPACTNESS = 0.35
_AREA_RTOL = 1e-7

Progress = Callable[[str, int, int], None]


def polygons_of(geom: BaseGeometry, min_area_m2: float = 0.0) -> list[Polygon]:
    """The polygons (area > min_area_m2) inside any shapely geometry."""
    if isinstance(geom, Polygon):
        return [geom] if not geom.is_empty and geom.area > min_area_m2 else []
    if hasattr(geom, "geoms"):
        return [p for g in geom.geoms for p in polygons_of(g, min_area_m2)]
    return []


def compactness(poly: BaseGeometry) -> float:
    """Isoperimetric quotient 4 pi A / P^2: 1 for a disc, 0.785 for a square, -> 0 for slivers."""
    perimeter = float(poly.length)
    return 4.0 * math.pi * float(poly.area) / (perimeter * perimeter) if perimeter > 0 else 0.0


@dataclass(frozen=True, slots=True)
class _Split:
    first: Polygon  # holds k / n of the area
    second: Polygon
    k: int
    score: float


def _halfplane(ux: float, uy: float, c: float, reach_m: float, below: bool) -> Polygon:
    """The half-plane {p : u.p <= c} (or >= c) clipped to a square of half-size reach_m."""
    vx, vy = -uy, ux  # along the cut line
    sign = -1.0 if below else 1.0
    ax, ay = c * ux, c * uy
    bx, by = ax + sign * reach_m * ux, ay + sign * reach_m * uy
    return Polygon(
        [
            (ax - reach_m * vx, ay - reach_m * vy),
            (ax + reach_m * vx, ay + reach_m * vy),
            (bx + reach_m * vx, by + reach_m * vy),
            (bx - reach_m * vx, by - reach_m * vy),
        ]
    )


def _long_axis_angle(poly: Polygon) -> float:
    """Direction (rad) of the longer side of the minimum rotated rectangle."""
    rect = shapely.minimum_rotated_rectangle(poly)
    coords = list(rect.exterior.coords) if isinstance(rect, Polygon) else []
    if len(coords) < 4:
        return 0.0
    (x0, y0), (x1, y1), (x2, y2) = coords[0], coords[1], coords[2]
    if math.hypot(x1 - x0, y1 - y0) >= math.hypot(x2 - x1, y2 - y1):
        return math.atan2(y1 - y0, x1 - x0)
    return math.atan2(y2 - y1, x2 - x1)


def _cut(poly: Polygon, angle_rad: float, fraction: float) -> tuple[BaseGeometry, BaseGeometry]:
    """Cut `poly` across direction angle_rad so the lower side holds `fraction` of its area."""
    ux, uy = math.cos(angle_rad), math.sin(angle_rad)
    coords = shapely.get_coordinates(poly)
    proj = coords[:, 0] * ux + coords[:, 1] * uy
    lo, hi = float(proj.min()), float(proj.max())
    minx, miny, maxx, maxy = poly.bounds
    reach_m = 4.0 * (abs(maxx) + abs(maxy) + abs(minx) + abs(miny) + (maxx - minx) + 1.0)
    total = float(poly.area)
    target = fraction * total
    shapely.prepare(poly)

    def excess(c: float) -> float:
        return float(poly.intersection(_halfplane(ux, uy, c, reach_m, True)).area) - target

    c = brentq(excess, lo, hi, xtol=1e-9 * (hi - lo + 1.0), rtol=1e-12, maxiter=200)
    below = poly.intersection(_halfplane(ux, uy, c, reach_m, True))
    # Both sides clipped by the same line (a difference would leave zero-width spikes).
    above = poly.intersection(_halfplane(ux, uy, c, reach_m, False))
    return below, above


def _connected(geom: BaseGeometry, total_m2: float) -> Polygon | None:
    parts = polygons_of(geom, _DUST_FRACTION * total_m2)
    if len(parts) != 1:
        return None
    return parts[0]


def _candidates(n: int, base_rad: float, wide: bool) -> Iterator[tuple[float, int]]:
    ks = (
        sorted({n // 2, n - n // 2})
        if not wide
        else sorted(range(1, n), key=lambda k: abs(2 * k - n))
    )
    offsets_deg = (0.0, 90.0, 30.0, -30.0, 60.0, -60.0) if not wide else tuple(range(0, 180, 10))
    for off in offsets_deg:
        for k in ks:
            # Cut across the long axis: the cut line is perpendicular to it.
            yield base_rad + math.radians(off), k


def _best_split(poly: Polygon, n: int) -> _Split:
    total = float(poly.area)
    base = _long_axis_angle(poly)
    best: _Split | None = None
    for wide in (False, True):
        for angle, k in _candidates(n, base, wide):
            try:
                below, above = _cut(poly, angle, k / n)
            except ValueError:
                continue
            first, second = _connected(below, total), _connected(above, total)
            if first is None or second is None:
                continue
            score = min(compactness(first), compactness(second))
            if best is None or score > best.score:
                best = _Split(first, second, k, score)
            if not wide and best.score >= _GOOD_COMPACTNESS:
                return best
        if best is not None:
            return best
    raise PlanError(
        f"cannot cut a {total:.0f} m^2 part of the area into connected regions for {n} drones"
    )


def partition(area: Polygon, n: int, progress: Progress | None = None) -> list[Polygon]:
    """`n` pairwise-disjoint connected regions of equal area whose union is `area`."""
    if n < 1:
        raise PlanError(f"need at least one drone, got {n}")
    if not isinstance(area, Polygon) or area.is_empty:
        raise PlanError("the flyable area must be one connected polygon")
    done: list[Polygon] = []
    stack: list[tuple[Polygon, int]] = [(area, n)]
    while stack:
        poly, count = stack.pop()
        if count == 1:
            done.append(poly)
            if progress is not None:
                progress("partition", len(done), n)
            continue
        split = _best_split(poly, count)
        stack.append((split.second, count - split.k))
        stack.append((split.first, split.k))
    logger.debug("partitioned %.0f m^2 into %d regions", area.area, n)
    return done
