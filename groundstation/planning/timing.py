"""Time-parameterization of a coverage path: the knots of `swarmcore.plan.Trajectory`.

Each straight leg is flown accelerate / cruise / decelerate (a triangle when the leg is too short
to reach cruise speed) with the camera facing the direction of travel; at every corner the drone
slows to a stop and turns on the spot at the yaw rate, then sets off along the next leg.
Collinear points (off the line by under `COLLINEAR_M`) are dropped from the path first, so the
drone does not stop for them. Position is continuous; the speed never exceeds the cruise speed
and the acceleration never exceeds `max_accel_m_s2` (up to the rounding of the stored knots,
0.1 mm and 0.1 ms: well under 0.1 %).
"""

from __future__ import annotations

import math
from collections.abc import Collection

from groundstation.planning.routing import Point
from swarmcore.frames import wrap_pi
from swarmcore.plan import Knot

COLLINEAR_M = 1e-3


def simplify(points: list[Point], keep: Collection[Point] = ()) -> list[Point]:
    """The path without repeated points and without collinear corners.

    A corner is dropped only if it lies within `COLLINEAR_M` of the straight line that replaces
    it (dropping a real corner could cut across a no-fly zone's edge), and never if it is one of
    `keep` (a point where the drone must stop, e.g. where a transit meets the coverage path).
    """
    pts: list[Point] = []
    for p in points:
        if not pts or math.dist(pts[-1], p) > 1e-6:
            pts.append(p)
    out: list[Point] = pts[:1]
    for i in range(1, len(pts) - 1):
        a, b, c = out[-1], pts[i], pts[i + 1]
        if b in keep or _off_chord_m(a, b, c) > COLLINEAR_M:
            out.append(b)
    if len(pts) > 1:
        out.append(pts[-1])
    return out


def _off_chord_m(a: Point, b: Point, c: Point) -> float:
    """Distance of b from the segment a-c (b is dropped if this is tiny and b lies between)."""
    ax, ay = c[0] - a[0], c[1] - a[1]
    length2 = ax * ax + ay * ay
    if length2 == 0.0:
        return math.dist(a, b)
    u = ((b[0] - a[0]) * ax + (b[1] - a[1]) * ay) / length2
    if not 0.0 <= u <= 1.0:
        return math.inf  # b is a reversal, not a point on the way
    return abs(ax * (b[1] - a[1]) - ay * (b[0] - a[0])) / math.sqrt(length2)


def knots_for_path(
    points: list[Point],
    altitude_m: float,
    cruise_speed_m_s: float,
    max_accel_m_s2: float,
    yaw_rate_rad_s: float,
    t0_s: float = 0.0,
    digits: int = 4,
    stops: Collection[Point] = (),
) -> tuple[list[Knot], int]:
    """Knots [t, x, y, z, psi, speed] for flying `points` at `altitude_m`; also the turn count.

    The drone stops at every corner and at every point of `stops` (kept even where the path runs
    straight on: `stop_times` finds when it is there). Values are rounded to `digits` decimals
    (0.1 mm, 0.1 ms): the trajectory's evaluator keeps position continuous whatever the rounding.
    """
    pts = simplify(points, stops)
    z = altitude_m
    if len(pts) == 1:
        x, y = pts[0]
        return [(float(t0_s), float(x), float(y), float(z), 0.0, 0.0)], 0

    def r(v: float) -> float:
        return round(float(v), digits)

    knots: list[Knot] = []
    t = t0_s
    psi = math.atan2(pts[1][1] - pts[0][1], pts[1][0] - pts[0][0])
    turns = 0

    def add(t_s: float, p: Point, psi_rad: float, speed: float) -> None:
        knot = (r(t_s), r(p[0]), r(p[1]), r(z), round(float(psi_rad), 6), r(speed))
        if knots and knot[0] <= knots[-1][0]:
            return  # a leg so short that rounding merged its knots
        knots.append(knot)

    add(t, pts[0], psi, 0.0)
    v = cruise_speed_m_s
    a = max_accel_m_s2
    for i in range(len(pts) - 1):
        p0, p1 = pts[i], pts[i + 1]
        heading = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        turn = wrap_pi(heading - psi)
        if i and abs(turn) > 0.0:
            psi += turn
            t += abs(turn) / yaw_rate_rad_s
            add(t, p0, psi, 0.0)
            turns += 1
        elif not i:
            psi = heading
        length = math.dist(p0, p1)
        ux, uy = (p1[0] - p0[0]) / length, (p1[1] - p0[1]) / length
        ramp = v * v / (2.0 * a)
        if length >= 2.0 * ramp:
            t_ramp = v / a
            q0 = (p0[0] + ux * ramp, p0[1] + uy * ramp)
            q1 = (p1[0] - ux * ramp, p1[1] - uy * ramp)
            t += t_ramp
            add(t, q0, psi, v)
            if length > 2.0 * ramp:
                t += (length - 2.0 * ramp) / v
                add(t, q1, psi, v)
            t += t_ramp
            add(t, p1, psi, 0.0)
        else:
            peak = math.sqrt(a * length)
            t_half = peak / a
            mid = (0.5 * (p0[0] + p1[0]), 0.5 * (p0[1] + p1[1]))
            t += t_half
            add(t, mid, psi, peak)
            t += t_half
            add(t, p1, psi, 0.0)
    return knots, turns


def stop_time_s(knots: list[Knot], point: Point, last: bool = False, digits: int = 4) -> float:
    """When the drone arrives at `point` (one of `knots_for_path`'s `stops`, where it stands
    still): the first arrival, or with `last` the arrival of its last stay there."""
    target = (round(float(point[0]), digits), round(float(point[1]), digits))
    at = [i for i, k in enumerate(knots) if (k[1], k[2]) == target and k[5] == 0.0]
    if not at:
        raise ValueError(f"the trajectory never stops at {point}")
    i = at[-1] if last else at[0]
    while last and i > 0 and i - 1 in at:
        i -= 1
    return knots[i][0]
