"""Keep-in / keep-out: stay inside the operating polygon and the altitude band, outside no-fly
polygons. Set-based tasks, active only near a boundary.

Each constraint is a 1-D task on the distance d into the allowed side (m): sigma = d, J = grad d
(horizontal unit vector for polygons, +-e3 for the altitude band). Activation
a = smoothstep((margin - d) / (margin / 2)): 0 beyond the margin, full authority within half
the margin. Desired rate k (margin - d) > 0: back towards the margin, so the lower tasks (the
reference, collision avoidance) can slide along the boundary but not cross it. For a polygon
the two nearest edges each give a row while the drone is on the allowed side, so a corner is held
by both of its edges; on the wrong side only the nearest boundary point counts (its direction
leads straight back).
(The paper promises no-fly zones in its conclusion; this is where they live.)
"""

from __future__ import annotations

from companion.control.fence import Geofence, PolygonArea
from companion.control.tasks.base import E3, TaskTerm, smoothstep
from companion.control.types import Vec4

EDGES_PER_POLYGON = 2
NEG_E3: Vec4 = (0.0, 0.0, -1.0, 0.0)


class BoundaryTask:
    """One boundary constraint: `kind` is 'keep_in', 'no_fly', 'floor' or 'ceiling'."""

    dim = 1
    __slots__ = ("area", "edge", "k_1_s", "kind", "level_m", "margin_m", "name")

    def __init__(
        self,
        kind: str,
        margin_m: float,
        k_1_s: float = 1.0,
        area: PolygonArea | None = None,
        edge: int = 0,
        level_m: float = 0.0,
        name: str | None = None,
    ) -> None:
        self.kind = kind
        self.margin_m = margin_m
        self.k_1_s = k_1_s
        self.area = area
        self.edge = edge
        self.level_m = level_m
        self.name = name or kind

    def _distance(self, p: Vec4) -> tuple[float, Vec4]:
        if self.kind == "floor":
            return p[2] - self.level_m, E3
        if self.kind == "ceiling":
            return self.level_m - p[2], NEG_E3
        assert self.area is not None
        rows = self.area.nearest_edges(p[0], p[1], self.edge + 1)
        d, gx, gy = rows[min(self.edge, len(rows) - 1)]
        if self.kind == "no_fly":
            return -d, (-gx, -gy, 0.0, 0.0)
        return d, (gx, gy, 0.0, 0.0)

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (self._distance(p)[0],)

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        return (self._distance(p)[1],)

    def activation(self, d_m: float) -> float:
        return smoothstep((self.margin_m - d_m) / (0.5 * self.margin_m))

    def term(self, p: Vec4) -> TaskTerm:
        d, row = self._distance(p)
        return TaskTerm(
            self.name, (row,), (self.k_1_s * (self.margin_m - d),), (d,), self.activation(d), True
        )


def active_boundary_tasks(
    fence: Geofence, p: Vec4, margin_xy_m: float, margin_z_m: float, k_1_s: float
) -> list[BoundaryTask]:
    """The fence constraints within their margin at pose p (nearest first within each kind)."""
    tasks: list[BoundaryTask] = []
    if fence.z_min_m is not None and p[2] - fence.z_min_m < margin_z_m:
        tasks.append(BoundaryTask("floor", margin_z_m, k_1_s, level_m=fence.z_min_m))
    if fence.z_max_m is not None and fence.z_max_m - p[2] < margin_z_m:
        tasks.append(BoundaryTask("ceiling", margin_z_m, k_1_s, level_m=fence.z_max_m))
    if fence.keep_in is not None:
        rows = fence.keep_in.nearest_edges(p[0], p[1], EDGES_PER_POLYGON)
        for i, (d, _, _) in enumerate(rows):
            if d < margin_xy_m and (i == 0 or rows[0][0] > 0.0):
                tasks.append(
                    BoundaryTask(
                        "keep_in", margin_xy_m, k_1_s, fence.keep_in, i, name=f"keep_in:{i}"
                    )
                )
    for j, area in enumerate(fence.no_fly):
        rows = area.nearest_edges(p[0], p[1], EDGES_PER_POLYGON)
        for i, (d, _, _) in enumerate(rows):
            if -d < margin_xy_m and (i == 0 or rows[0][0] < 0.0):
                tasks.append(
                    BoundaryTask("no_fly", margin_xy_m, k_1_s, area, i, name=f"no_fly{j}:{i}")
                )
    return tasks
