"""Independent checks of a planned mission, shared by the planning tests."""

from __future__ import annotations

import itertools
import math

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from swarmcore.plan import Trajectory


def sampled_footprint(
    traj: Trajectory, swath_m: float, length_m: float, step_m: float
) -> BaseGeometry:
    """Union of the camera footprint (swath x length rectangle centred on the drone, rotated to
    its yaw) at poses sampled along the trajectory every `step_m` of travel, and at every knot."""
    times: list[float] = []
    for k0, k1 in itertools.pairwise(traj.knots):
        dist = math.dist(k0[1:3], k1[1:3])
        n = max(1, math.ceil(dist / step_m))
        times.extend(np.linspace(k0[0], k1[0], n + 1)[:-1].tolist())
    times.append(traj.knots[-1][0])
    half_w, half_l = 0.5 * swath_m, 0.5 * length_m
    rings = []
    for t in times:
        (x, y, _, psi), _ = traj.sample(t)
        c, s = math.cos(psi), math.sin(psi)
        corners = [(-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w)]
        rings.append([(x + a * c - b * s, y + a * s + b * c) for a, b in corners])
    return shapely.union_all(shapely.polygons(rings))


def path_line(traj: Trajectory) -> LineString:
    pts = [k[1:3] for k in traj.knots]
    if len(pts) == 1:
        pts = pts * 2
    return LineString(pts)


def max_step_speed(traj: Trajectory, dt_s: float) -> tuple[float, float]:
    """(largest speed seen between samples dt_s apart, largest speed of the reported rate)."""
    ts = np.arange(traj.start_time_s - 1.0, traj.end_time_s + 1.0, dt_s)
    prev = None
    step_max = rate_max = 0.0
    for t in ts:
        (x, y, z, _), (vx, vy, vz, _) = traj.sample(float(t))
        rate_max = max(rate_max, math.sqrt(vx * vx + vy * vy + vz * vz))
        if prev is not None:
            step_max = max(step_max, math.dist(prev, (x, y, z)) / dt_s)
        prev = (x, y, z)
    return step_max, rate_max


def in_interior_length(line: LineString, zones: list[Polygon], margin_m: float = 0.01) -> float:
    """Length of `line` strictly inside any zone (shrunk by margin_m to ignore the boundary)."""
    total = 0.0
    for z in zones:
        inner = z.buffer(-margin_m)
        if not inner.is_empty:
            total += float(line.intersection(inner).length)
    return total
