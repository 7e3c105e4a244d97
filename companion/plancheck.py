"""A plan checked against what this drone can and may fly, before it flies it: pure, no I/O.

    reasons = check_plan(plan, sysid, config.envelope, home=None)   # [] : fine
    if reasons:
        refuse(refusal_text(reasons))                                 # the PlanAck's reason

Each reason is one line. The checks, on this drone's entry (a plan that carries a signature may
still be wrong: a planner bug, a plan made for another vehicle or site):

- finite numbers only: a NaN or an infinity anywhere in the plan refuses it (the plan's models
  refuse them on load; a plan built in code may skip that), and no other check runs; the same
  for knot times that do not increase or a negative knot speed;
- heights: every trajectory knot within the entry's `altitude_band_m` and at least
  `MIN_PATROL_HEIGHT_M` above the launch point (the plan's heights are above it, see
  `swarmcore.plan`; z is linear between knots, so the knots bound the whole trajectory);
- speeds, knot to knot, against the companion's `VelocityEnvelope`: the peak horizontal speed,
  climb, descent and yaw rate of every segment (exact for the knots' constant-acceleration
  profile), and the plan's cruise and Phase 2 orbit speeds;
- the keep-in (`Plan.keep_in_polygon`): every region, the launch point and every trajectory
  segment (the transit out, the coverage path, the transit back) inside it;
- the home, when known (`home`: geodetic, as the autopilot reports it, or mission-frame x, y):
  the plan's origin within `MAX_ORIGIN_DISTANCE_M` of it. The home's altitude and its place in
  the keep-in are `companion.flightplan.check_home`'s, once the vehicle reports it.

Reasons are aggregated: one per kind of fault and part of the trajectory, naming the worst
segment and how many more there are, so a bad plan of thousands of knots gives a few lines.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import shapely

from companion.motion import VelocityEnvelope
from swarmcore.errors import PlanError
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.plan import DronePlan, Plan

MIN_PATROL_HEIGHT_M = 5.0
"""The lowest a trajectory may fly above the launch point, m (ArduCopter's take-off hands over
at 2 m; below 5 m a drone meets people, vehicles and trees at the launch site)."""

MAX_ORIGIN_DISTANCE_M = 5000.0
"""The plan's origin must lie within this horizontal distance of the vehicle's home, m: a plan
for another site is refused even before the home is checked against its keep-in."""

HEIGHT_SLACK_M = 1e-3
"""Rounding of the stored heights (0.1 mm) and of the band's shift: within this counts as in."""
SPEED_SLACK = 1.0 + 1e-3
"""Relative slack on speeds: stored knots are rounded (0.1 mm, 0.1 ms), which moves a peak
speed computed from them by far less than this."""
KEEP_IN_SLACK_M = 0.01
"""A point this close outside the keep-in's edge counts as inside (rounding of the rings)."""
SAMPLE_STEP_M = 1.0
"""Outside parts of a segment or region are sampled this finely to say how far out they go."""

REFUSAL_MAX_CHARS = 500
"""`swarmcore.wire.PlanAck.reason`'s limit."""


def check_plan(
    plan: Plan,
    sysid: int,
    envelope: VelocityEnvelope,
    home: GeoPoint | tuple[float, float] | None = None,
) -> list[str]:
    """Why drone `sysid` must not fly `plan` (one line each), or [] when it may."""
    where = _first_non_finite(plan.model_dump(), "plan")
    if where is not None:
        return [f"{where} is not a finite number"]
    try:
        entry = plan.drone(sysid)
    except PlanError as exc:
        return [str(exc)]
    broken = _broken_knots(_knots(entry))
    if broken is not None:
        return [broken]
    return [
        *_check_heights(entry),
        *_check_speeds(plan, entry, envelope),
        *_check_keep_in(plan, entry),
        *_check_origin(plan, home),
    ]


def refusal_text(reasons: Sequence[str]) -> str:
    """The PlanAck reason for a refused plan: the reasons joined, cut to the wire's limit."""
    text = "plan refused: " + "; ".join(reasons)
    if len(text) <= REFUSAL_MAX_CHARS:
        return text
    return text[: REFUSAL_MAX_CHARS - 3] + "..."


def _first_non_finite(value: Any, path: str) -> str | None:
    """The dotted path of the first NaN or infinity in a dumped model, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else path
    if isinstance(value, Mapping):
        items: Iterator[tuple[Any, Any]] = iter(value.items())
    elif isinstance(value, list | tuple):
        items = enumerate(value)
    else:
        return None
    for key, item in items:
        found = _first_non_finite(item, f"{path}.{key}")
        if found is not None:
            return found
    return None


def _knots(entry: DronePlan) -> np.ndarray:
    """The trajectory's knots as an (n, 6) array: t, x, y, z, psi, speed."""
    return np.asarray(entry.trajectory.knots, dtype=float).reshape(-1, 6)


def _broken_knots(knots: np.ndarray) -> str | None:
    """Why the knots are no trajectory (times not increasing, a negative speed), or None: what
    the plan's model refuses on load, checked again here since nothing else holds without it."""
    late = np.flatnonzero(np.diff(knots[:, 0]) <= 0.0)
    if len(late):
        i = int(late[0]) + 1
        return f"trajectory knot {i}: time {knots[i, 0]:.3f} s does not increase"
    negative = np.flatnonzero(knots[:, 5] < 0.0)
    if len(negative):
        return f"trajectory knot {int(negative[0])}: negative speed {knots[negative[0], 5]:.1f} m/s"
    return None


def _part(entry: DronePlan, t_s: float) -> str:
    """Which part of the trajectory the segment starting at `t_s` belongs to."""
    if entry.patrol_window_s is None:
        return "trajectory"
    start_s, end_s = entry.patrol_window_s
    if t_s < start_s:
        return "transit out"
    if t_s >= end_s:
        return "transit back"
    return "coverage path"


def _segment(knots: np.ndarray, i: int) -> str:
    return f"knots {i}-{i + 1}, t {knots[i, 0]:.1f}-{knots[i + 1, 0]:.1f} s"


def _worst(
    entry: DronePlan, knots: np.ndarray, excess: np.ndarray
) -> Iterator[tuple[str, int, int]]:
    """For each part of the trajectory with segments where `excess` > 0: (part, worst segment,
    how many more segments of that part exceed)."""
    bad = np.flatnonzero(excess > 0.0)
    by_part: dict[str, list[int]] = {}
    for i in bad:
        by_part.setdefault(_part(entry, float(knots[i, 0])), []).append(int(i))
    for part, segments in by_part.items():
        worst = max(segments, key=lambda i: float(excess[i]))
        yield part, worst, len(segments) - 1


def _more(count: int) -> str:
    return f" (and {count} more segment{'s' if count > 1 else ''})" if count else ""


def _check_heights(entry: DronePlan) -> list[str]:
    knots = _knots(entry)
    low_m, high_m = entry.altitude_band_m
    z = knots[:, 3]
    floor_m = max(low_m, MIN_PATROL_HEIGHT_M)
    floor = (f"the altitude band's {low_m:.1f} m" if low_m >= MIN_PATROL_HEIGHT_M
             else f"the floor of {MIN_PATROL_HEIGHT_M:.1f} m above the launch point")
    checks = (
        ("below", floor, z < floor_m - HEIGHT_SLACK_M, int(np.argmin(z))),
        ("above", f"the altitude band's {high_m:.1f} m", z > high_m + HEIGHT_SLACK_M,
         int(np.argmax(z))),
    )
    reasons = []
    for side, limit, bad, worst in checks:
        count = int(np.count_nonzero(bad))
        if count:
            reasons.append(
                f"trajectory height {z[worst]:.1f} m {side} {limit} (knot {worst}, "
                f"t {knots[worst, 0]:.1f} s; {count} knot{'s' if count > 1 else ''})"
            )
    return reasons


def _peak_rates(knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment: the peak horizontal speed, vertical speed (signed, m/s) and |yaw rate|
    (rad/s). Along a segment the velocity is f'(tau) (p1 - p0) with f' linear in time, peaking
    at max(speed0, speed1) / (mean speed x T), or 1 / T when both stored speeds are zero."""
    t, x, y, z, psi, speed = knots.T
    period_s = np.diff(t)
    s0, s1 = speed[:-1], speed[1:]
    mean = 0.5 * (s0 + s1)
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.where(mean > 0.0, np.maximum(s0, s1) / (mean * period_s), 1.0 / period_s)
    horizontal = factor * np.hypot(np.diff(x), np.diff(y))
    vertical = factor * np.diff(z)
    yaw = np.abs(np.diff(psi)) / period_s
    return horizontal, vertical, yaw


def _check_speeds(plan: Plan, entry: DronePlan, envelope: VelocityEnvelope) -> list[str]:
    reasons = []
    params = plan.parameters
    top_m_s = envelope.max_horizontal_m_s
    if params.cruise_speed_m_s > top_m_s * SPEED_SLACK:
        reasons.append(
            f"cruise speed {params.cruise_speed_m_s:.1f} m/s above the envelope's {top_m_s:.1f} m/s"
        )
    orbit_m_s = params.orbit_radius_m * math.radians(params.orbit_rate_deg_s)
    if orbit_m_s > top_m_s * SPEED_SLACK:
        reasons.append(
            f"orbit speed {orbit_m_s:.1f} m/s (radius x rate) above the envelope's "
            f"{top_m_s:.1f} m/s"
        )
    knots = _knots(entry)
    if len(knots) < 2:
        return reasons
    horizontal, vertical, yaw = _peak_rates(knots)
    limits = (
        ("speed", horizontal, envelope.max_horizontal_m_s, "m/s", 1.0),
        ("climb", vertical, envelope.max_up_m_s, "m/s", 1.0),
        ("descent", -vertical, envelope.max_down_m_s, "m/s", 1.0),
        ("yaw rate", yaw, envelope.max_yaw_rate_rad_s, "deg/s", math.degrees(1.0)),
    )
    for name, values, limit, unit, scale in limits:
        for part, i, more in _worst(entry, knots, values - limit * SPEED_SLACK):
            reasons.append(
                f"{part} {name} {values[i] * scale:.1f} {unit} above the envelope's "
                f"{limit * scale:.1f} {unit} ({_segment(knots, i)}){_more(more)}"
            )
    return reasons


def _outside_m(keep_in: Any, geometry: Any) -> float:
    """How far `geometry` reaches outside the polygon `keep_in` (0 if it stays inside), m: its
    vertices, and the part outside sampled every SAMPLE_STEP_M along its edges."""
    coords = [shapely.get_coordinates(geometry)]
    outside = geometry.difference(keep_in)
    if not outside.is_empty:
        edges = outside.boundary if outside.geom_type.endswith("Polygon") else outside
        coords.append(shapely.get_coordinates(shapely.segmentize(edges, SAMPLE_STEP_M)))
    points = shapely.points(np.concatenate(coords))
    return float(np.max(shapely.distance(keep_in, points)))


def _check_keep_in(plan: Plan, entry: DronePlan) -> list[str]:
    keep_in = plan.keep_in_polygon().as_shapely()
    shapely.prepare(keep_in)
    reasons = []
    for n, region in enumerate(entry.region, start=1):
        out_m = _outside_m(keep_in, shapely.Polygon(region.exterior))
        if out_m > KEEP_IN_SLACK_M:
            reasons.append(f"region {n} leaves the keep-in by {out_m:.1f} m")
    start = shapely.Point(entry.start_m)
    start_out_m = float(keep_in.distance(start))
    if start_out_m > KEEP_IN_SLACK_M:
        x_m, y_m = entry.start_m
        reasons.append(
            f"launch point ({x_m:.1f}, {y_m:.1f}) is {start_out_m:.1f} m outside the keep-in"
        )
    knots = _knots(entry)
    xy = knots[:, 1:3]
    if len(knots) < 2:
        point_out_m = float(keep_in.distance(shapely.Point(xy[0])))
        if point_out_m > KEEP_IN_SLACK_M:
            reasons.append(f"trajectory is {point_out_m:.1f} m outside the keep-in")
        return reasons
    lines = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))
    inside = shapely.covers(keep_in, lines)
    excess = np.zeros(len(lines))
    for leaving in np.flatnonzero(~inside):
        excess[leaving] = _outside_m(keep_in, lines[leaving]) - KEEP_IN_SLACK_M
    for part, i, more in _worst(entry, knots, excess):
        reasons.append(
            f"{part} leaves the keep-in by {excess[i] + KEEP_IN_SLACK_M:.1f} m "
            f"({_segment(knots, i)}){_more(more)}"
        )
    return reasons


def _check_origin(plan: Plan, home: GeoPoint | tuple[float, float] | None) -> list[str]:
    if home is None:
        return []
    if isinstance(home, GeoPoint):
        x_m, y_m, _ = LocalTangentPlane(plan.origin.to_geopoint()).to_enu(home)
    else:
        x_m, y_m = home
    if not (math.isfinite(x_m) and math.isfinite(y_m)):
        return [f"the vehicle's home ({x_m}, {y_m}) is not a finite position"]
    distance_m = math.hypot(x_m, y_m)
    if distance_m > MAX_ORIGIN_DISTANCE_M:
        return [
            f"the plan's origin is {distance_m / 1000.0:.1f} km from the vehicle's home "
            f"(at most {MAX_ORIGIN_DISTANCE_M / 1000.0:.0f} km): a plan for another site"
        ]
    return []
