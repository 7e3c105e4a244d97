"""`groundstation plan`: GeoJSON area -> plan directory (the paper's offline phase)."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from groundstation.planning.area_input import (
    ground_altitude,
    make_local,
    parse_launch,
    parse_starts,
    read_geojson,
)
from groundstation.planning.energy import DEFAULT_PROFILE, load_profile
from groundstation.planning.outputs import write_plan_directory
from groundstation.planning.planner import PlanOptions, PlanResult, plan_local
from swarmcore.errors import ConfigError, PlanError
from swarmcore.geodesy import GeoPoint, parse_lat_lon_alt
from swarmcore.plan import VehicleProfile

logger = logging.getLogger(__name__)

NAME = "plan"


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the `plan` subcommand."""
    d = PlanOptions()
    p = subparsers.add_parser(
        NAME,
        help="plan a mission: GeoJSON area -> regions and coverage trajectories",
        description=(
            "Partition a GeoJSON area (RFC 7946 lon,lat) into one equal-area region per drone "
            "and plan a boustrophedon coverage trajectory for each. Features with "
            '"no_fly": true are no-fly zones; Point features are launch points '
            '(property "drone": sysid). Heights in the plan are above the ground (--ground-alt-m, '
            "above mean sea level) at each drone's launch point. See docs/planning.md."
        ),
    )
    p.add_argument("--area", required=True, type=Path, help="GeoJSON file of the area")
    p.add_argument("--drones", type=int, help="number of drones (default: the start points)")
    p.add_argument("--out", required=True, type=Path, help="plan directory to create")
    p.add_argument("--force", action="store_true", help="replace a non-empty --out directory")
    p.add_argument("--sysids", help="drone MAVLink system ids, comma separated (default 1..N)")
    p.add_argument(
        "--launch",
        help=(
            "launch points 'LAT,LON[;LAT,LON...]', one per drone in drone order, or one for all "
            "(replace the GeoJSON points): each drone transits from it to its region and back"
        ),
    )
    p.add_argument("--starts", help="the former name of --launch (one point per drone)")
    p.add_argument(
        "--ground-alt-m",
        type=float,
        help=(
            "the site's ground elevation above mean sea level, m: the plan's z = 0 (default: the "
            "mean of the GeoJSON heights if every position has one, else 0 with a warning)"
        ),
    )
    p.add_argument(
        "--home-alt-tolerance",
        type=float,
        default=d.home_alt_tolerance_m,
        help="the companion refuses a home further than this above or below the ground, m",
    )
    p.add_argument(
        "--keep-in-margin",
        type=float,
        default=d.keep_in_margin_m,
        help="the keep-in reaches this far beyond the area, m",
    )
    p.add_argument(
        "--origin",
        help="mission origin 'LAT,LON[,ALT]' (default: area centre; ALT = --ground-alt-m)",
    )
    p.add_argument("--mission-id", help="mission id (default: random)")
    p.add_argument("--altitude", type=float, default=d.altitude_m, help="patrol altitude, m")
    p.add_argument(
        "--altitude-band",
        type=float,
        default=d.altitude_band_half_m,
        help="half-width of each drone's allowed altitude band around --altitude, m",
    )
    p.add_argument("--fov", type=float, default=d.camera_fov_deg, help="camera FOV, deg")
    p.add_argument(
        "--gimbal-pitch", type=float, default=d.gimbal_pitch_deg, help="deg; -90 = nadir"
    )
    p.add_argument("--overlap", type=float, default=d.side_overlap, help="side overlap, 0..1")
    p.add_argument("--speed", type=float, default=d.cruise_speed_m_s, help="cruise speed, m/s")
    p.add_argument("--accel", type=float, default=d.max_accel_m_s2, help="acceleration, m/s^2")
    p.add_argument(
        "--yaw-rate", type=float, default=d.yaw_rate_deg_s, help="turn-on-the-spot rate, deg/s"
    )
    p.add_argument("--sigma-ca", type=float, default=d.sigma_ca_m, help="sigma_CA, m")
    p.add_argument(
        "--orbit-rate", type=float, default=d.orbit_rate_deg_s, help="Phase 2 orbit rate, deg/s"
    )
    p.add_argument(
        "--orbit-radius", type=float, default=d.orbit_radius_m, help="Phase 2 orbit radius, m"
    )
    p.add_argument(
        "--recruit-distance", type=float, default=d.recruit_distance_m, help="Phase 3 recruit, m"
    )
    p.add_argument("--ring-radius", type=float, default=None, help="Phase 3 ring radius, m")
    p.add_argument(
        "--confirm-frames", type=int, default=d.confirmation_frames, help="frames to confirm"
    )
    p.add_argument(
        "--frame-rate", type=float, default=d.camera_frame_rate_hz, help="detector rate, Hz"
    )
    p.add_argument(
        "--vehicle-profile",
        type=Path,
        help=(
            "the drones' energy profile, YAML (deploy/vehicles/; default: ArduCopter SITL's "
            "default quad, 3300 mAh, 28 A)"
        ),
    )
    p.add_argument(
        "--fit-battery",
        choices=("warn", "sorties"),
        default=d.fit_battery,
        help=(
            "a flight that does not fit the battery with its reserve: warn (default), or split "
            "the drone's patrol into sorties that fit (an error if it cannot)"
        ),
    )
    p.add_argument(
        "--budget-targets",
        type=int,
        default=d.budget_targets,
        help="targets each flight's energy budget allows for (Phase 2 and 3 detours; 0: none)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress, no summary table")
    p.set_defaults(func=run)


def _sysids(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise PlanError(f"--sysids must be comma-separated integers, got {text!r}") from None


class _Progress:
    """Progress on stderr for long plans: shown only once planning has taken over a second."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.t0 = time.monotonic()
        self.last_s = 0.0

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.monotonic() - self.t0
        if not self.enabled or now < 1.0 or (now - self.last_s < 0.5 and done != total):
            return
        self.last_s = now
        print(f"  {stage}: {done}/{total} ({now:.1f} s)", file=sys.stderr)


def summary_table(result: PlanResult) -> str:
    """Per-drone and total metrics as a fixed-width table (entry and back: the transits)."""
    head = (
        f"{'drone':>5} {'area m2':>11} {'path m':>10} {'entry m':>9} {'back m':>8} {'turns':>6} "
        f"{'time':>9} {'covered':>8} {'ratio':>6}"
    )
    rows = [head, "-" * len(head)]

    def fmt_time(s: float) -> str:
        return f"{int(s // 60)}:{int(s % 60):02d}"

    def row(name: str, m: object) -> str:
        from swarmcore.plan import Metrics

        assert isinstance(m, Metrics)
        return (
            f"{name:>5} {m.area_m2:11.0f} {m.path_length_m:10.0f} {m.entry_length_m:9.0f} "
            f"{m.return_length_m:8.0f} {m.turns:6d} {fmt_time(m.flight_time_s):>9} "
            f"{100 * m.covered_fraction:7.2f}% {m.path_ratio:6.3f}"
        )

    rows.extend(row(str(d.sysid), d.metrics) for d in result.drones)
    rows.append("-" * len(head))
    rows.append(row("all", result.totals))
    return "\n".join(rows)


def energy_table(result: PlanResult) -> str:
    """Per drone (and per sortie) the flight time, the events allowance, the charge and the
    share of the battery, and whether it fits with the reserve."""
    vehicle = result.plan.vehicle
    assert vehicle is not None
    head = (
        f"{'drone':>5} {'flight':>7} {'events':>7} {'total':>7} {'charge mAh':>11} "
        f"{'battery':>8} {'fits':>5}"
    )
    rows = [
        f"energy: {vehicle.name}, {vehicle.capacity_mah:.0f} mAh, reserve "
        f"{100 * vehicle.reserve_frac:.0f} % (flight: climb, trajectory, landing; events: the "
        "targets budgeted)",
        head,
        "-" * len(head),
    ]

    def fmt(s: float) -> str:
        return f"{int(s // 60)}:{int(s % 60):02d}"

    for sysid, d in sorted(result.plan.drones.items()):
        flights = [(str(sysid), d.energy)] if not d.sorties else []
        flights += [(f"{sysid}.{i + 1}", s.energy) for i, s in enumerate(d.sorties)]
        for name, e in flights:
            assert e is not None
            rows.append(
                f"{name:>5} {fmt(e.flight_time_s):>7} {fmt(e.event_time_s):>7} "
                f"{fmt(e.flight_time_s + e.event_time_s):>7} {e.charge_mah:11.0f} "
                f"{100 * e.battery_share:7.1f}% {'yes' if e.fits else 'NO':>5}"
            )
    return "\n".join(rows)


def _vehicle(path: Path | None) -> VehicleProfile:
    return DEFAULT_PROFILE if path is None else load_profile(path)


def _ground_alt(args: argparse.Namespace, origin: GeoPoint | None) -> float | None:
    """--ground-alt-m, or the ALT of --origin LAT,LON,ALT (both: they must agree), or None."""
    origin_alt = origin.alt_m if origin is not None and args.origin.count(",") == 2 else None
    given: float | None = args.ground_alt_m
    if given is not None and origin_alt is not None and given != origin_alt:
        raise PlanError(
            f"--ground-alt-m {given:g} and the --origin altitude {origin_alt:g} differ: give the "
            "ground altitude once"
        )
    return given if given is not None else origin_alt


def _launch_points(args: argparse.Namespace) -> tuple[list[GeoPoint] | None, bool]:
    """(--launch or --starts points, whether one point is for every drone)."""
    if args.launch is not None and args.starts is not None:
        raise PlanError("give --launch or --starts (its former name), not both")
    if args.launch is not None:
        points = parse_launch(args.launch)
        return points, len(points) == 1
    return (parse_starts(args.starts) if args.starts else None), False


def run(args: argparse.Namespace) -> int:
    """Plan and write the plan directory; PlanError for any bad input (nothing written)."""
    t0 = time.monotonic()
    vehicle = _vehicle(args.vehicle_profile)
    geo = read_geojson(args.area)
    try:
        origin: GeoPoint | None = parse_lat_lon_alt(args.origin) if args.origin else None
    except ConfigError as exc:
        raise PlanError(f"bad --origin: {exc}") from None
    ground_m, warnings = ground_altitude(geo, _ground_alt(args, origin))
    starts_geo, one_for_all = _launch_points(args)
    if one_for_all and starts_geo is not None and args.drones is not None:
        starts_geo = starts_geo * args.drones
    local = make_local(geo, origin, starts_geo, ground_alt_m=ground_m)
    sysids = _sysids(args.sysids)
    starts = local.starts or None
    given = [s for s in local.start_sysids if s is not None]
    if given and len(given) != len(local.start_sysids):
        raise PlanError("either every start point or none has a 'drone' property", str(args.area))
    if sysids is None and given:
        sysids = given
    n = args.drones
    if n is None:
        if starts is None:
            raise PlanError("give --drones N (or launch points, one per drone)")
        n = len(starts)
    if args.launch is not None and starts is not None and len(starts) != n:
        raise PlanError(
            f"--launch has {len(starts)} points for {n} drones: give one per drone (in drone "
            "order) or one for all"
        )
    opts = PlanOptions(
        altitude_m=args.altitude,
        altitude_band_half_m=args.altitude_band,
        camera_fov_deg=args.fov,
        gimbal_pitch_deg=args.gimbal_pitch,
        side_overlap=args.overlap,
        cruise_speed_m_s=args.speed,
        max_accel_m_s2=args.accel,
        yaw_rate_deg_s=args.yaw_rate,
        sigma_ca_m=args.sigma_ca,
        orbit_rate_deg_s=args.orbit_rate,
        orbit_radius_m=args.orbit_radius,
        recruit_distance_m=args.recruit_distance,
        ring_radius_m=args.ring_radius,
        confirmation_frames=args.confirm_frames,
        camera_frame_rate_hz=args.frame_rate,
        mission_id=args.mission_id,
        home_alt_tolerance_m=args.home_alt_tolerance,
        keep_in_margin_m=args.keep_in_margin,
        vehicle=vehicle,
        budget_targets=args.budget_targets,
        fit_battery=args.fit_battery,
    )
    progress = _Progress(not args.quiet)
    result = plan_local(
        local.area,
        local.no_fly,
        n,
        local.origin,
        opts,
        starts,
        sysids,
        progress=progress,
        no_fly_names=local.no_fly_where,
    )
    out = write_plan_directory(result, local.plane, args.out, force=args.force)
    for line in warnings:  # after success: a failure stays one line
        print(f"groundstation plan: {line}", file=sys.stderr)
    for line in result.warnings:
        print(f"groundstation plan: warning: {line}", file=sys.stderr)
    if not args.quiet:
        print(summary_table(result))
        print(energy_table(result))
        print(
            f"plan {result.plan.mission_id} for {n} drones written to {out} "
            f"in {time.monotonic() - t0:.2f} s"
        )
    return 0
