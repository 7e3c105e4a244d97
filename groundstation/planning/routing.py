"""Shortest paths that stay inside a polygon (which may have holes): a visibility graph.

The shortest path between two points inside a polygon is a polyline whose inner vertices are
reflex vertices of the polygon (where its boundary turns away from the interior). The graph of
reflex vertices that see each other is built once per polygon; a query adds its two end points
and runs Dijkstra. Paths may run along the boundary (never outside it).
"""

from __future__ import annotations

import logging
import math

import numpy as np
import shapely
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from swarmcore.errors import PlanError

logger = logging.getLogger(__name__)

Point = tuple[float, float]


def _reflex_vertices(poly: Polygon) -> list[Point]:
    oriented = orient(poly, 1.0)  # exterior CCW, holes CW: the interior is always on the left
    out: list[Point] = []
    for ring in (oriented.exterior, *oriented.interiors):
        pts = np.asarray(ring.coords)[:-1]
        prev = np.roll(pts, 1, axis=0)
        nxt = np.roll(pts, -1, axis=0)
        a, b = pts - prev, nxt - pts
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        out.extend((float(x), float(y)) for (x, y), c in zip(pts, cross, strict=True) if c < 0)
    return out


class Router:
    """Shortest paths inside `poly` (its boundary included)."""

    def __init__(self, poly: Polygon, tolerance_m: float = 1e-6) -> None:
        scale = max(1.0, *(abs(v) for v in poly.bounds))
        self._inside = poly.buffer(tolerance_m * scale, join_style="mitre")
        shapely.prepare(self._inside)
        self._nodes = _reflex_vertices(poly)
        self._graph: np.ndarray | None = None

    def sees(self, a: Point, b: Point) -> bool:
        """Whether the straight segment a-b stays inside the polygon."""
        if a == b:
            return bool(self._inside.covers(shapely.points(a)))
        return bool(self._inside.covers(LineString([a, b])))

    def _sees_many(self, a: Point, targets: list[Point]) -> np.ndarray:
        if not targets:
            return np.zeros(0, dtype=bool)
        lines = shapely.linestrings(
            [[a, t] if t != a else [a, (a[0] + 1e-9, a[1])] for t in targets]
        )
        return np.asarray(shapely.covers(self._inside, lines), dtype=bool)

    def _node_graph(self) -> np.ndarray:
        if self._graph is None:
            n = len(self._nodes)
            graph = np.full((n, n), np.inf)
            pts = np.asarray(self._nodes) if n else np.zeros((0, 2))
            for i in range(n):
                rest = self._nodes[i + 1 :]
                vis = self._sees_many(self._nodes[i], rest)
                for j_off in np.nonzero(vis)[0]:
                    j = i + 1 + int(j_off)
                    d = float(np.hypot(*(pts[i] - pts[j])))
                    graph[i, j] = graph[j, i] = d
            self._graph = graph
            logger.debug("visibility graph: %d reflex vertices", n)
        return self._graph

    def path(self, a: Point, b: Point) -> list[Point]:
        """The shortest polyline from a to b inside the polygon (end points included)."""
        if self.sees(a, b):
            return [a, b]
        nodes = self._nodes
        n = len(nodes)
        graph = np.full((n + 2, n + 2), np.inf)
        graph[:n, :n] = self._node_graph()
        for idx, p in ((n, a), (n + 1, b)):
            vis = self._sees_many(p, nodes)
            for j in np.nonzero(vis)[0]:
                d = math.dist(p, nodes[int(j)])
                graph[idx, j] = graph[j, idx] = d
        graph[np.isinf(graph)] = 0.0  # csgraph: zero = no edge
        dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
        if not math.isfinite(dist[n + 1]):
            raise PlanError(f"no path inside the area from {a} to {b}")
        out = [b]
        k = n + 1
        while pred[k] >= 0 and k != n:
            k = int(pred[k])
            out.append(a if k == n else nodes[k])
        out.reverse()
        return out
