"""Keep-in / keep-out: stay inside the operating polygon and the altitude band, outside no-fly
polygons. Set-based tasks: a velocity barrier, acting only when the rest of the stack would
break it.

Each constraint is a 1-D task on the distance d into the allowed side (m): sigma = d, J = grad d
(horizontal unit vector for polygons, +-e3 for the altitude band). The barrier is
d_dot >= r_min = -k (d - d_stop), d_stop = margin / 2: the drone may approach the boundary, ever
slower, down to d_stop (and is sent back at k (d_stop - d) if closer). The task's rate is r_min;
its activation is not a function of d but of how much the command of the tasks below it would
break the barrier: a = smoothstep((r_min - J u_0) / band) (`barrier_activation`, computed by
the controller from the command u_0 of the stack without the fence). So the task is off while
the command respects the barrier, and blends in continuously over a `band` (m/s) of violation;
once active it sets d_dot = r_min, a loop of gain k on d. (A switch on d with a smoothstep over
the margin instead, as before, gave a gain of 3/margin x the outward speed at the band's middle,
3 1/s at 5 m/s: with a vehicle lagging about a second that oscillates across the margin with a
period of about 3.6 s, as ArduCopter did in issue 15.)
For a polygon the two nearest edges each give a row while the drone is on the allowed side, so
a corner is held by both of its edges; on the wrong side only the nearest boundary point counts
(its direction leads straight back). Candidates are the constraints closer than d_stop + the
fastest approach speed / k (beyond it no command can break the barrier), so the candidate set
changing never switches anything on.
(The paper promises no-fly zones in its conclusion; this is where they live.)
"""

from __future__ import annotations

from collections.abc import Sequence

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

    @property
    def stop_m(self) -> float:
        """d_stop: where the barrier brings the approach to rest."""
        return 0.5 * self.margin_m

    def min_rate_m_s(self, d_m: float) -> float:
        """r_min = -k (d - d_stop): the slowest d_dot allowed at distance d."""
        return -self.k_1_s * (d_m - self.stop_m)

    def term(self, p: Vec4) -> TaskTerm:
        """Rate r_min, activation 1: the controller replaces it by `barrier_activation`."""
        d, row = self._distance(p)
        return TaskTerm(self.name, (row,), (self.min_rate_m_s(d),), (d,), 1.0, True)


def barrier_activation(term: TaskTerm, u: Sequence[float], band_m_s: float) -> float:
    """smoothstep((r_min - J u) / band): 0 while the command u keeps the barrier of a
    `BoundaryTask` term, 1 once it breaks it by `band_m_s` or more, C1 in between."""
    row = term.jacobian[0]
    rate = row[0] * u[0] + row[1] * u[1] + row[2] * u[2] + row[3] * u[3]
    return smoothstep((term.rate[0] - rate) / band_m_s)


def active_boundary_tasks(
    fence: Geofence,
    p: Vec4,
    margin_xy_m: float,
    margin_z_m: float,
    k_1_s: float,
    speed_xy_m_s: float = 0.0,
    speed_z_m_s: float = 0.0,
) -> list[BoundaryTask]:
    """The fence constraints a command of at most `speed_xy_m_s` horizontally and `speed_z_m_s`
    vertically could break at pose p: within d_stop + speed / k (nearest first within each
    kind); with speeds 0, those within d_stop."""
    reach_xy = 0.5 * margin_xy_m + speed_xy_m_s / k_1_s
    reach_z = 0.5 * margin_z_m + speed_z_m_s / k_1_s
    tasks: list[BoundaryTask] = []
    if fence.z_min_m is not None and p[2] - fence.z_min_m < reach_z:
        tasks.append(BoundaryTask("floor", margin_z_m, k_1_s, level_m=fence.z_min_m))
    if fence.z_max_m is not None and fence.z_max_m - p[2] < reach_z:
        tasks.append(BoundaryTask("ceiling", margin_z_m, k_1_s, level_m=fence.z_max_m))
    if fence.keep_in is not None:
        rows = fence.keep_in.nearest_edges(p[0], p[1], EDGES_PER_POLYGON)
        for i, (d, _, _) in enumerate(rows):
            if d < reach_xy and (i == 0 or rows[0][0] > 0.0):
                tasks.append(
                    BoundaryTask(
                        "keep_in", margin_xy_m, k_1_s, fence.keep_in, i, name=f"keep_in:{i}"
                    )
                )
    for j, area in enumerate(fence.no_fly):
        rows = area.nearest_edges(p[0], p[1], EDGES_PER_POLYGON)
        for i, (d, _, _) in enumerate(rows):
            if -d < reach_xy and (i == 0 or rows[0][0] < 0.0):
                tasks.append(
                    BoundaryTask("no_fly", margin_xy_m, k_1_s, area, i, name=f"no_fly{j}:{i}")
                )
    return tasks
