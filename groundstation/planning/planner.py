"""The mission planner in the local frame: flyable area -> regions -> trajectories -> a Plan.

With launch points (`starts`, one per drone) each drone's trajectory is: a transit from its launch
point to the entry of its coverage path, the coverage path, and a transit back to the launch
point, all at the patrol height; the transits are shortest paths in the free space outside every
no-fly zone and hole (a straight line where nothing is in the way). The plan's keep-in is the
area (holes filled) widened by `keep_in_margin_m` plus a corridor of `corridor_half_width_m`
around every transit.
"""

from __future__ import annotations

import itertools
import logging
import math
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry import LineString, Polygon, box
from shapely.geometry import Point as ShapelyPoint
from shapely.geometry.base import BaseGeometry

from groundstation.planning.camera import Footprint, footprint
from groundstation.planning.coverage import CoveragePath, plan_coverage, swept_area
from groundstation.planning.energy import (
    DEFAULT_PROFILE,
    EventBudget,
    Flight,
    SortieContext,
    check_profile_for_plan,
    climb_flight,
    estimate,
    event_flight,
    knots_flight,
    landing_flight,
    sortie_transits,
    split_sorties,
)
from groundstation.planning.partition import partition, polygons_of
from groundstation.planning.routing import Point, Router
from groundstation.planning.timing import knots_for_path, stop_time_s
from swarmcore.errors import PlanError
from swarmcore.geodesy import MAX_TANGENT_PLANE_RADIUS_M, GeoPoint
from swarmcore.plan import (
    DronePlan,
    EnergyEstimate,
    Metrics,
    MissionParameters,
    Origin,
    Plan,
    PolygonENU,
    Sortie,
    Trajectory,
    VehicleProfile,
)

logger = logging.getLogger(__name__)

Progress = Callable[[str, int, int], None]

GRID_M = 1e-4
"""Regions are snapped to this grid (the plan stores coordinates to 0.1 mm)."""


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """Planner settings; the defaults are the paper's (20 m, 90 deg nadir camera, 5 deg/s)."""

    altitude_m: float = 20.0
    camera_fov_deg: float = 90.0
    gimbal_pitch_deg: float = -90.0
    side_overlap: float = 0.2
    cruise_speed_m_s: float = 5.0
    max_accel_m_s2: float = 1.0
    yaw_rate_deg_s: float = 30.0
    altitude_band_half_m: float = 5.0
    sigma_ca_m: float = 10.0
    orbit_rate_deg_s: float = 5.0
    orbit_radius_m: float = 10.0
    recruit_distance_m: float = 300.0
    ring_radius_m: float | None = None
    confirmation_frames: int = 5
    camera_frame_rate_hz: float = 10.0
    mission_id: str | None = None
    home_alt_tolerance_m: float = 25.0
    """Written into the plan: the companion refuses a home further above or below the ground."""
    keep_in_margin_m: float = 20.0
    """The keep-in reaches this far beyond the area."""
    corridor_half_width_m: float = 20.0
    """The keep-in holds this much on either side of every transit leg."""
    max_launch_distance_m: float = 5000.0
    """A launch point further than this from the area is refused."""
    vehicle: VehicleProfile = DEFAULT_PROFILE
    """The drones' energy profile (capacity, currents, reserve): the plan's energy estimates."""
    budget_targets: int = 1
    """Targets budgeted per flight in the energy estimate (Phase 2 and 3 detours; 0: none)."""
    fit_battery: str = "warn"
    """'warn': a flight that does not fit the battery is a warning; 'sorties': such a drone's
    trajectory is split into sorties that fit (PlanError if it cannot be)."""


@dataclass(frozen=True, slots=True)
class DroneResult:
    sysid: int
    region: Polygon
    start: Point
    coverage: CoveragePath
    trajectory: Trajectory
    metrics: Metrics
    path: list[Point] = field(default_factory=list)
    """The whole flown path: transit out, coverage, transit back (the coverage path's waypoints
    and the return leg)."""
    return_leg: list[Point] = field(default_factory=list)
    """The transit back to the launch point (empty without one), from the last lane's end."""

    @property
    def transit_legs(self) -> list[list[Point]]:
        """The transit polylines (out and back), each from or to the launch point."""
        out = self.coverage.waypoints[: self.coverage.entry_vertices]
        return [leg for leg in (out, self.return_leg) if len(leg) >= 2]


@dataclass(frozen=True, slots=True)
class PlanResult:
    plan: Plan
    drones: list[DroneResult]
    footprint: Footprint
    totals: Metrics
    no_fly: list[Polygon] = field(default_factory=list)
    keep_in: Polygon | None = None
    warnings: list[str] = field(default_factory=list)
    """Energy warnings (a flight that does not fit the battery), one line each."""
    sortie_legs: dict[int, list[list[Point]]] = field(default_factory=dict)
    """Per drone, the transits its sorties add (launch point to break point and back)."""


def _check_options(opts: PlanOptions, fp: Footprint) -> None:
    positive = {
        "altitude": opts.altitude_m,
        "cruise speed": opts.cruise_speed_m_s,
        "acceleration": opts.max_accel_m_s2,
        "yaw rate": opts.yaw_rate_deg_s,
        "sigma_CA": opts.sigma_ca_m,
        "orbit rate": opts.orbit_rate_deg_s,
        "camera frame rate": opts.camera_frame_rate_hz,
    }
    positive |= {
        "home altitude tolerance": opts.home_alt_tolerance_m,
        "keep-in margin": opts.keep_in_margin_m,
        "corridor half-width": opts.corridor_half_width_m,
        "largest launch distance": opts.max_launch_distance_m,
    }
    for name, value in positive.items():
        if not (math.isfinite(value) and value > 0.0):
            raise PlanError(f"{name} must be a positive number, got {value}")
    if not (math.isfinite(opts.altitude_band_half_m) and opts.altitude_band_half_m >= 0.0):
        raise PlanError(f"altitude band must be >= 0 m, got {opts.altitude_band_half_m}")
    if not 0.0 <= opts.side_overlap < 1.0:
        raise PlanError(f"side overlap must be in [0, 1), got {opts.side_overlap}")
    if opts.fit_battery not in ("warn", "sorties"):
        raise PlanError(f"fit-battery must be 'warn' or 'sorties', got {opts.fit_battery!r}")
    if opts.budget_targets < 0:
        raise PlanError(f"targets budgeted must be 0 or more, got {opts.budget_targets}")
    if opts.confirmation_frames < 1:
        raise PlanError(f"confirmation frames must be at least 1, got {opts.confirmation_frames}")
    # A target must stay in view for `confirmation_frames` successive frames (PAPER-NOTES).
    length_m = fp.back_m + fp.front_m
    v_max = length_m * opts.camera_frame_rate_hz / opts.confirmation_frames
    if opts.cruise_speed_m_s > v_max:
        raise PlanError(
            f"cruise speed {opts.cruise_speed_m_s} m/s is too fast to see a target in "
            f"{opts.confirmation_frames} successive frames at {opts.camera_frame_rate_hz} Hz with "
            f"a {length_m:.1f} m footprint (at most {v_max:.1f} m/s)"
        )


def _polygon_enu(poly: Polygon, digits: int = 4) -> PolygonENU:
    def ring(coords: object) -> list[tuple[float, float]]:
        pts = np.asarray(coords)[:-1, :2]
        return [(round(float(x), digits), round(float(y), digits)) for x, y in pts]

    return PolygonENU(
        exterior=ring(poly.exterior.coords), holes=[ring(h.coords) for h in poly.interiors]
    )


def _assign(regions: list[Polygon], starts: list[Point]) -> list[int]:
    """region index for each start: the assignment minimizing the total distance to the regions."""
    cost = np.array([[r.distance(ShapelyPoint(s)) for r in regions] for s in starts])
    rows, cols = linear_sum_assignment(cost)
    out = [0] * len(starts)
    for r, c in zip(rows, cols, strict=True):
        out[int(r)] = int(c)
    return out


def _free_space(
    area: Polygon, no_fly: BaseGeometry, starts: list[Point], margin_m: float
) -> BaseGeometry:
    """A box around the area, the start points and the no-fly zones (so a route may go round
    a zone that reaches outside the area), without the no-fly zones."""
    pts = [*area.exterior.coords, *starts]
    if not no_fly.is_empty:
        minx, miny, maxx, maxy = no_fly.bounds
        pts.extend([(minx, miny), (maxx, maxy)])
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    env = box(min(xs) - margin_m, min(ys) - margin_m, max(xs) + margin_m, max(ys) + margin_m)
    return env.difference(no_fly)


def _check_launches(
    starts: list[Point],
    sysids: list[int],
    flyable: Polygon,
    area: Polygon,
    no_fly: list[Polygon],
    no_fly_names: list[str] | None,
    max_distance_m: float,
) -> None:
    """PlanError for a launch point inside a no-fly zone or hole, or too far from the area."""
    names = no_fly_names if no_fly_names is not None and len(no_fly_names) == len(no_fly) else None
    for i, s in enumerate(starts):
        what = f"launch point {i + 1} (drone {sysids[i]})"
        pt = ShapelyPoint(s)
        for j, zone in enumerate(no_fly):
            if zone.contains(pt):
                raise PlanError(
                    f"{what} is inside a no-fly zone", names[j] if names else f"no-fly zone {j + 1}"
                )
        for j, hole in enumerate(area.interiors):
            if Polygon(hole).contains(pt):
                raise PlanError(f"{what} is inside hole {j + 1} of the area (never flown over)")
        distance_m = float(flyable.distance(pt))
        if distance_m > max_distance_m:
            raise PlanError(
                f"{what} is {distance_m / 1000:.1f} km from the area, more than "
                f"{max_distance_m / 1000:g} km"
            )
        if math.hypot(*s) > MAX_TANGENT_PLANE_RADIUS_M:
            raise PlanError(
                f"{what} is {math.hypot(*s) / 1000:.1f} km from the mission origin, more than a "
                f"local tangent plane holds ({MAX_TANGENT_PLANE_RADIUS_M / 1000:g} km)"
            )


def _keep_in(area: Polygon, legs: list[list[Point]], opts: PlanOptions) -> Polygon:
    """The area (holes filled) widened by the margin, plus a corridor around every transit leg;
    a simple polygon (any hole the corridors enclose is filled too)."""
    shapes: list[BaseGeometry] = [Polygon(area.exterior).buffer(opts.keep_in_margin_m, 4)]
    shapes.extend(LineString(leg).buffer(opts.corridor_half_width_m, 4) for leg in legs)
    union = shapely.union_all(shapes)
    if not isinstance(union, Polygon):  # every transit ends in the area: cannot happen
        raise PlanError("the keep-in (area plus transit corridors) is not one polygon")
    # Overlapping round caps leave vertices millimetres apart: dropped (moves the edge < 1 cm).
    filled = Polygon(union.exterior).simplify(0.01, preserve_topology=True)
    assert isinstance(filled, Polygon)
    keep_in = _snap(filled)
    return keep_in if keep_in.is_valid else filled


def _path_length(points: list[Point]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


def plan_local(
    area: Polygon,
    no_fly: list[Polygon],
    n_drones: int,
    origin: GeoPoint,
    options: PlanOptions,
    starts: list[Point] | None = None,
    sysids: list[int] | None = None,
    progress: Progress | None = None,
    no_fly_names: list[str] | None = None,
) -> PlanResult:
    """Plan a mission over `area` (mission ENU metres) minus the `no_fly` polygons.

    `starts` (one per drone, in the order of `sysids`) are the drones' launch points: each
    trajectory begins with a transit from it and ends with a transit back to it. Without them
    each drone starts at the entry of its coverage path and regions are given to the drones from
    west to east. `origin.alt_m` is the ground elevation above mean sea level (the plan's z = 0).
    `no_fly_names` (one per `no_fly` polygon) name them in errors.
    """
    opts = options
    fp = footprint(opts.altitude_m, opts.camera_fov_deg, opts.gimbal_pitch_deg)
    _check_options(opts, fp)
    if n_drones < 1:
        raise PlanError(f"need at least one drone, got {n_drones}")
    sysids = list(sysids) if sysids is not None else list(range(1, n_drones + 1))
    if len(sysids) != n_drones or len(set(sysids)) != n_drones:
        raise PlanError(f"need {n_drones} distinct drone ids, got {sysids}")
    if any(not 1 <= s <= 255 for s in sysids):
        raise PlanError(f"drone ids must be MAVLink system ids 1..255, got {sysids}")
    if starts is not None and len(starts) != n_drones:
        raise PlanError(f"{len(starts)} start points for {n_drones} drones")

    blocked, flyable = _flyable(area, no_fly)
    spacing_m = fp.swath_m * (1.0 - opts.side_overlap)
    fp_area = fp.swath_m * (fp.back_m + fp.front_m)
    share = flyable.area / n_drones
    if share < fp_area:
        raise PlanError(
            f"the flyable area ({flyable.area:.0f} m^2) is too small for {n_drones} drones: "
            f"each region would be {share:.0f} m^2, less than one camera footprint "
            f"({fp_area:.0f} m^2 at {opts.altitude_m} m)"
        )
    if starts is not None:
        _check_launches(
            starts, sysids, flyable, area, no_fly, no_fly_names, opts.max_launch_distance_m
        )

    # On a 0.1 mm grid (what the plan stores) shared cut edges are exactly shared, which keeps
    # later overlay operations (coverage, metrics, users' GIS) robust.
    flyable = _snap(flyable)
    regions = [_snap(r) for r in partition(flyable, n_drones, progress)]
    if starts is None:  # west to east
        region_of = sorted(
            range(n_drones), key=lambda j: (regions[j].centroid.x, regions[j].centroid.y)
        )
    else:
        region_of = _assign(regions, starts)

    entry_router: Router | None = None
    if starts is not None and not blocked.is_empty:
        free = _free_space(flyable, blocked, starts, 2.0 * fp.swath_m + 10.0)
        entry_router = Router(_component_with_all(free, starts, flyable))

    drones: list[DroneResult] = []
    window_of: dict[int, tuple[float, float]] = {}
    for i, sysid in enumerate(sysids):
        start = starts[i] if starts is not None else None
        drone, window = _plan_drone(
            sysid, regions[region_of[i]], start, fp, spacing_m, opts, entry_router
        )
        drones.append(drone)
        window_of[sysid] = window
        if progress is not None:
            progress("coverage", i + 1, n_drones)

    params = MissionParameters(
        altitude_m=opts.altitude_m,
        altitude_reference="launch",
        home_alt_tolerance_m=opts.home_alt_tolerance_m,
        camera_fov_deg=opts.camera_fov_deg,
        gimbal_pitch_deg=opts.gimbal_pitch_deg,
        side_overlap=opts.side_overlap,
        swath_m=round(fp.swath_m, 4),
        lane_spacing_m=round(spacing_m, 4),
        cruise_speed_m_s=opts.cruise_speed_m_s,
        max_accel_m_s2=opts.max_accel_m_s2,
        yaw_rate_deg_s=opts.yaw_rate_deg_s,
        sigma_ca_m=opts.sigma_ca_m,
        orbit_rate_deg_s=opts.orbit_rate_deg_s,
        orbit_radius_m=opts.orbit_radius_m,
        recruit_distance_m=opts.recruit_distance_m,
        ring_radius_m=opts.ring_radius_m,
        confirmation_frames=opts.confirmation_frames,
        camera_frame_rate_hz=opts.camera_frame_rate_hz,
    )
    no_fly_all = polygons_of(blocked)
    no_fly_enu = [_polygon_enu(p) for p in no_fly_all]
    band = (
        max(0.0, opts.altitude_m - opts.altitude_band_half_m),
        opts.altitude_m + opts.altitude_band_half_m,
    )
    energy = _energy(drones, window_of, flyable, opts, entry_router)
    legs = [leg for d in drones for leg in d.transit_legs]
    legs.extend(leg for e in energy.values() for leg in e.legs)
    keep_in = _keep_in(area, legs, opts)
    plan = Plan(
        mission_id=opts.mission_id or uuid.uuid4().hex[:12],
        origin=Origin.from_geopoint(origin),
        parameters=params,
        keep_in=_polygon_enu(keep_in),
        drones={
            d.sysid: DronePlan(
                sysid=d.sysid,
                region=[_polygon_enu(d.region)],
                no_fly=no_fly_enu,
                altitude_band_m=band,
                start_m=(round(d.start[0], 4), round(d.start[1], 4)),
                trajectory=d.trajectory,
                patrol_window_s=window_of[d.sysid],
                metrics=d.metrics,
                energy=energy[d.sysid].whole,
                sorties=energy[d.sysid].sorties,
            )
            for d in drones
        },
        vehicle=opts.vehicle,
    )
    warnings = check_profile_for_plan(opts.vehicle, opts.cruise_speed_m_s)
    warnings += [w for e in energy.values() for w in e.warnings]
    return PlanResult(
        plan,
        drones,
        fp,
        _totals(drones, spacing_m),
        no_fly_all,
        keep_in,
        warnings,
        {sysid: e.legs for sysid, e in energy.items() if e.legs},
    )


@dataclass(frozen=True, slots=True)
class _DroneEnergy:
    whole: EnergyEstimate
    sorties: list[Sortie]
    legs: list[list[Point]]
    warnings: list[str]


def _diameter_m(poly: Polygon) -> float:
    hull = np.asarray(poly.convex_hull.exterior.coords)
    diffs = hull[:, None, :] - hull[None, :, :]
    return float(np.sqrt((diffs**2).sum(axis=-1)).max())


def _energy(
    drones: list[DroneResult],
    window_of: dict[int, tuple[float, float]],
    flyable: Polygon,
    opts: PlanOptions,
    router: Router | None,
) -> dict[int, _DroneEnergy]:
    """Each drone's energy estimate and, with fit_battery 'sorties', its sorties."""
    profile = opts.vehicle
    rate_rad_s = math.radians(opts.orbit_rate_deg_s)
    budget = EventBudget(
        targets=opts.budget_targets,
        reach_m=min(opts.recruit_distance_m, _diameter_m(flyable)),
        speed_m_s=opts.cruise_speed_m_s,
        orbit_s=2.0 * math.pi / rate_rad_s,
        orbit_speed_m_s=opts.orbit_radius_m * rate_rad_s,
    )
    events = event_flight(profile, budget)
    usable_pct = 100.0 * (1.0 - profile.reserve_frac)

    def route(a: Point, b: Point) -> list[Point]:
        return router.path(a, b) if router is not None else [a, b]

    out: dict[int, _DroneEnergy] = {}
    for d in drones:
        knots = d.trajectory.knots
        flight: Flight = (
            climb_flight(profile, opts.altitude_m)
            + knots_flight(profile, knots)
            + landing_flight(profile, opts.altitude_m)
        )
        whole = estimate(profile, flight, events)
        sorties: list[Sortie] = []
        legs: list[list[Point]] = []
        warnings: list[str] = []
        if not whole.fits and opts.fit_battery == "sorties":
            ctx = SortieContext(
                profile=profile,
                height_m=opts.altitude_m,
                launch=d.start,
                route=route,
                speed_m_s=opts.cruise_speed_m_s,
                accel_m_s2=opts.max_accel_m_s2,
                yaw_rate_rad_s=math.radians(opts.yaw_rate_deg_s),
                events=events,
                patrol_window_s=window_of[d.sysid],
            )
            try:
                sorties = split_sorties(ctx, d.trajectory)
            except PlanError as exc:
                raise PlanError(f"drone {d.sysid}: {exc}") from None
            legs = sortie_transits(ctx, d.trajectory, sorties)
        elif not whole.fits:
            warnings.append(
                f"drone {d.sysid}'s flight needs {100 * whole.battery_share:.0f} % of its "
                f"{profile.capacity_mah:.0f} mAh battery ({_mmss(whole.flight_time_s)} of flight "
                f"and {_mmss(whole.event_time_s)} for {opts.budget_targets} target(s)), more than "
                f"the {usable_pct:.0f} % usable with the reserve: use a bigger pack "
                "(--vehicle-profile), more drones, or --fit-battery sorties"
            )
        out[d.sysid] = _DroneEnergy(whole, sorties, legs, warnings)
    return out


def _mmss(time_s: float) -> str:
    return f"{int(time_s // 60)}:{int(time_s % 60):02d}"


def _flyable(area: Polygon, no_fly: list[Polygon]) -> tuple[BaseGeometry, Polygon]:
    """(everything not to be flown over: holes and no-fly zones, the one flyable polygon)."""
    blocked = shapely.union_all([*no_fly, *(Polygon(h) for h in area.interiors)])
    parts = polygons_of(area.difference(blocked), 1.0)
    if not parts:
        raise PlanError("the no-fly zones and holes cover the whole area")
    if len(parts) > 1:
        sizes = ", ".join(f"{p.area:.0f}" for p in sorted(parts, key=lambda p: -p.area))
        raise PlanError(
            f"the flyable area is in {len(parts)} separate parts ({sizes} m^2): "
            "plan each part on its own"
        )
    return blocked, parts[0]


def _plan_drone(
    sysid: int,
    region: Polygon,
    start: Point | None,
    fp: Footprint,
    spacing_m: float,
    opts: PlanOptions,
    entry_router: Router | None,
) -> tuple[DroneResult, tuple[float, float]]:
    """The drone's plan and its patrol window (when it reaches its first lane, leaves its last)."""
    cov = plan_coverage(region, fp, spacing_m, start, entry_router)
    first = cov.waypoints[max(cov.entry_vertices - 1, 0)]
    last = cov.waypoints[-1]
    back: list[Point] = []
    if start is not None and math.dist(last, start) > 1e-6:
        back = entry_router.path(last, start) if entry_router else [last, start]
    path = [*cov.waypoints, *back[1:]]
    knots, turns = knots_for_path(
        path,
        opts.altitude_m,
        opts.cruise_speed_m_s,
        opts.max_accel_m_s2,
        math.radians(opts.yaw_rate_deg_s),
        stops=(first, last),
    )
    traj = Trajectory(knots=knots)
    window = (stop_time_s(knots, first), stop_time_s(knots, last, last=True))
    area_m2 = float(region.area)
    entry_m = _path_length(cov.waypoints[: cov.entry_vertices])
    back_m = _path_length(back)
    total_m = traj.length_m()
    covered = float(region.intersection(swept_area(cov.waypoints, fp)).area) / area_m2
    metrics = Metrics(
        area_m2=round(area_m2, 3),
        path_length_m=round(total_m, 3),
        entry_length_m=round(entry_m, 3),
        return_length_m=round(back_m, 3),
        turns=turns,
        flight_time_s=round(traj.duration_s, 3),
        covered_fraction=round(covered, 6),
        path_ratio=round((total_m - entry_m - back_m) / (area_m2 / spacing_m), 4),
    )
    result = DroneResult(
        sysid,
        region,
        start if start is not None else cov.waypoints[0],
        cov,
        traj,
        metrics,
        path,
        back,
    )
    return result, window


def _snap(poly: Polygon) -> Polygon:
    snapped = shapely.set_precision(poly, GRID_M)
    if not isinstance(snapped, Polygon) or snapped.is_empty:
        return poly
    # Rebuilt from its coordinates: a set_precision result keeps the grid as its precision model
    # and later operations (a 1 um buffer) would collapse on it.
    return Polygon(snapped.exterior.coords, [h.coords for h in snapped.interiors])


def _component_with_all(free: BaseGeometry, starts: list[Point], flyable: Polygon) -> Polygon:
    """The part of the free space that holds every launch point and the flyable area."""
    inside = flyable.representative_point()
    for part in polygons_of(free):
        grown = part.buffer(1e-6)
        if grown.covers(inside) and all(grown.covers(ShapelyPoint(s)) for s in starts):
            return part
    raise PlanError("the no-fly zones wall some launch points off from the area")


def _totals(drones: list[DroneResult], spacing_m: float) -> Metrics:
    area = sum(d.metrics.area_m2 for d in drones)
    length = sum(d.metrics.path_length_m for d in drones)
    entry = sum(d.metrics.entry_length_m for d in drones)
    back = sum(d.metrics.return_length_m for d in drones)
    return Metrics(
        area_m2=round(area, 3),
        path_length_m=round(length, 3),
        entry_length_m=round(entry, 3),
        return_length_m=round(back, 3),
        turns=sum(d.metrics.turns for d in drones),
        flight_time_s=max(d.metrics.flight_time_s for d in drones),
        covered_fraction=round(
            sum(d.metrics.covered_fraction * d.metrics.area_m2 for d in drones) / area, 6
        ),
        path_ratio=round((length - entry - back) / (area / spacing_m), 4),
    )
