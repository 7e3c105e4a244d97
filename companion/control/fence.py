"""The drone's airspace: keep-in polygon, altitude band, no-fly polygons (mission ENU frame).

Built once (validated with shapely, vertices stored counter-clockwise as plain floats) and read
every tick. `signed_distance_m` is a closed form over the polygon's edges rather than a shapely
call because the controller also needs the gradient (the direction to the nearest boundary
point) and a per-tick cost of a few microseconds; the unit tests check it against shapely.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import shapely
from shapely.geometry import Polygon

from companion.control.errors import ControlConfigError

Point2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class PolygonArea:
    """A simple polygon (no holes) given by its vertices, stored counter-clockwise, not closed."""

    vertices: tuple[Point2, ...]
    _edges: tuple[tuple[float, float, float, float, float], ...] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        pts = [(float(x), float(y)) for x, y in self.vertices]
        if len(pts) >= 2 and pts[0] == pts[-1]:
            pts = pts[:-1]
        if len(pts) < 3 or not all(math.isfinite(c) for p in pts for c in p):
            raise ControlConfigError("PolygonArea", f"need >= 3 finite vertices, got {pts}")
        poly = Polygon(pts)
        if not poly.is_valid or poly.area <= 0.0:
            reason = shapely.is_valid_reason(poly)
            raise ControlConfigError("PolygonArea", f"not a simple polygon: {reason}")
        if not poly.exterior.is_ccw:
            pts.reverse()
        object.__setattr__(self, "vertices", tuple(pts))
        edges = []
        for i, (ax, ay) in enumerate(pts):
            bx, by = pts[(i + 1) % len(pts)]
            dx, dy = bx - ax, by - ay
            edges.append((ax, ay, dx, dy, dx * dx + dy * dy))
        object.__setattr__(self, "_edges", tuple(edges))

    @classmethod
    def from_shapely(cls, polygon: Polygon) -> PolygonArea:
        if polygon.interiors:
            raise ControlConfigError("PolygonArea", "polygons with holes are not supported")
        coords = [(float(x), float(y)) for x, y, *_ in polygon.exterior.coords]
        return cls(tuple(coords))

    def signed_distance_m(self, x_m: float, y_m: float) -> tuple[float, float, float]:
        """(d, gx, gy): distance to the boundary, positive inside; (gx, gy) = grad d, a unit vector.

        The gradient points into the polygon. On the boundary itself it is the edge's inward normal.
        """
        return self.nearest_edges(x_m, y_m, 1)[0]

    def nearest_edges(
        self, x_m: float, y_m: float, count: int = 2
    ) -> list[tuple[float, float, float]]:
        """The `count` nearest edges as (d, gx, gy), nearest first, d signed (positive inside).

        For each edge, d is the distance to that segment with the polygon's inside/outside sign,
        and (gx, gy) its gradient (a unit vector into the polygon). For the nearest edge, d is
        the signed distance to the polygon boundary.
        """
        inside = False
        found: list[tuple[float, float, float, float, float]] = []
        for ax, ay, dx, dy, len2 in self._edges:
            # crossing-number test (ray towards +x)
            by = ay + dy
            if (ay > y_m) != (by > y_m) and x_m < ax + (y_m - ay) * dx / dy:
                inside = not inside
            t = ((x_m - ax) * dx + (y_m - ay) * dy) / len2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            ex, ey = x_m - (ax + t * dx), y_m - (ay + t * dy)
            found.append((ex * ex + ey * ey, ex, ey, dx, dy))
        found.sort(key=lambda item: item[0])
        sign = 1.0 if inside else -1.0
        rows = []
        for d2, ex, ey, dx, dy in found[:count]:
            d = math.sqrt(d2)
            if d > 1e-9:
                rows.append((sign * d, sign * ex / d, sign * ey / d))
            else:  # on the boundary: inward normal of a CCW edge is the direction rotated +90 deg
                norm = math.hypot(dx, dy)
                rows.append((0.0, -dy / norm, dx / norm))
        return rows


@dataclass(frozen=True, slots=True)
class Geofence:
    """Where the drone may fly: inside `keep_in` (if any), between `z_min_m` and `z_max_m`
    (absolute z in the mission frame, either may be None), outside every `no_fly` polygon."""

    keep_in: PolygonArea | None = None
    z_min_m: float | None = None
    z_max_m: float | None = None
    no_fly: tuple[PolygonArea, ...] = ()

    def __post_init__(self) -> None:
        for name, value in (("z_min_m", self.z_min_m), ("z_max_m", self.z_max_m)):
            if value is not None and not math.isfinite(value):
                raise ControlConfigError("Geofence", f"{name} is not finite: {value}")
        if self.z_min_m is not None and self.z_max_m is not None and self.z_min_m >= self.z_max_m:
            raise ControlConfigError(
                "Geofence", f"empty altitude band [{self.z_min_m}, {self.z_max_m}]"
            )

    @classmethod
    def build(
        cls,
        keep_in: Sequence[Point2] | None = None,
        z_min_m: float | None = None,
        z_max_m: float | None = None,
        no_fly: Sequence[Sequence[Point2]] = (),
    ) -> Geofence:
        return cls(
            keep_in=PolygonArea(tuple(keep_in)) if keep_in is not None else None,
            z_min_m=z_min_m,
            z_max_m=z_max_m,
            no_fly=tuple(PolygonArea(tuple(p)) for p in no_fly),
        )

    def contains(self, x_m: float, y_m: float, z_m: float) -> bool:
        """True if the point is in the allowed airspace (boundaries count as inside)."""
        if self.keep_in is not None and self.keep_in.signed_distance_m(x_m, y_m)[0] < 0.0:
            return False
        if self.z_min_m is not None and z_m < self.z_min_m:
            return False
        if self.z_max_m is not None and z_m > self.z_max_m:
            return False
        return all(area.signed_distance_m(x_m, y_m)[0] <= 0.0 for area in self.no_fly)
