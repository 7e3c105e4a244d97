"""What this drone flies, from its plan and its vehicle's home: pure, no I/O.

    flight = FlightPlan.build(plan, config, home)    # HomeRefused: one line, nothing armed

The plan's heights are above each drone's launch point (`altitude_reference: launch`): the
mission frame's z is `alt - origin.alt_m` (metres above the plan's ground, the same datum for
every drone, so collision avoidance compares heights), and this drone flies its trajectory and
altitude band shifted up by its home's z. The home comes from the autopilot (HOME_POSITION,
above mean sea level) and is checked before anything is armed:
- its altitude against the plan's ground (`Plan.home_offset_m`, `home_alt_tolerance_m`), and
  against the vehicle's own GLOBAL_POSITION_INT alt - relative_alt (one datum on the vehicle);
- its place against the keep-in (the area plus the launch corridors): a home outside everything
  the drone may fly is refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from shapely.geometry import Polygon

from companion.config import AgentConfig
from companion.control import Geofence, PolygonArea
from companion.mission.types import MissionConfig
from companion.plancheck import check_plan, refusal_text
from swarmcore.errors import ConfigError, PlanError, SwarmError
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.plan import Plan, Trajectory

HOME_DATUM_AGREEMENT_M = 3.0
"""HOME_POSITION and GLOBAL_POSITION_INT alt - relative_alt must agree this well on the ground."""


class HomeRefused(SwarmError):
    """The vehicle's home does not fit the plan: the companion says why and flies nothing."""


@dataclass(frozen=True, slots=True)
class VehicleHome:
    """What the autopilot says of its home: HOME_POSITION (altitude above mean sea level), and
    the height datum of its position reports (GLOBAL_POSITION_INT alt - relative_alt)."""

    home: GeoPoint
    position_datum_alt_m: float | None = None


@dataclass(frozen=True, slots=True)
class FlightPlan:
    """This drone's part of the plan, in the mission frame, at its own launch height."""

    sysid: int
    home_z_m: float  # the home's z in the mission frame (metres above the plan's ground)
    home_xy_m: tuple[float, float]
    trajectory: Trajectory
    fence: Geofence

    @classmethod
    def build(cls, plan: Plan, config: AgentConfig, vehicle: VehicleHome) -> FlightPlan:
        """Check the home against the plan and build what the drone flies (HomeRefused)."""
        entry = plan.drone(config.sysid)
        reasons = check_plan(plan, config.sysid, config.envelope, home=vehicle.home)
        if reasons:  # a plan given with --plan or from the cache meets its first check here
            raise HomeRefused(refusal_text(reasons))
        home_z_m, home_xy_m = check_home(plan, vehicle)
        keep_in = keep_in_area(plan)
        no_fly = tuple(PolygonArea.from_shapely(Polygon(poly.exterior)) for poly in entry.no_fly)
        low_m, high_m = entry.altitude_band_m
        fence = Geofence(
            keep_in=keep_in, no_fly=no_fly, z_min_m=low_m + home_z_m, z_max_m=high_m + home_z_m
        )
        return cls(
            sysid=config.sysid,
            home_z_m=home_z_m,
            home_xy_m=home_xy_m,
            trajectory=entry.trajectory.shifted(home_z_m),
            fence=fence,
        )


def check_home(plan: Plan, vehicle: VehicleHome) -> tuple[float, tuple[float, float]]:
    """The home's z and (x, y) in the mission frame; HomeRefused says why it cannot be flown."""
    home = vehicle.home
    datum = vehicle.position_datum_alt_m
    if datum is not None and abs(datum - home.alt_m) > HOME_DATUM_AGREEMENT_M:
        raise HomeRefused(
            f"the vehicle's home altitude ({home.alt_m:.1f} m above sea level, HOME_POSITION) "
            f"and its position reports (alt - relative_alt = {datum:.1f} m) disagree"
        )
    try:
        plan.home_offset_m(home.alt_m)
    except PlanError as exc:
        raise HomeRefused(str(exc)) from None
    x_m, y_m, z_m = LocalTangentPlane(plan.origin.to_geopoint()).to_enu(home)
    clearance_m = plan.keep_in_clearance_m(x_m, y_m)
    if clearance_m < 0.0:
        raise HomeRefused(
            f"the vehicle's home ({home.lat_deg:.6f}, {home.lon_deg:.6f}) is {-clearance_m:.0f} m "
            "outside the area and its launch corridors: plan with this launch point "
            "(groundstation plan --launch)"
        )
    return z_m, (x_m, y_m)


def keep_in_area(plan: Plan) -> PolygonArea:
    """The swarm's operating polygon (the area, its margin and the launch corridors)."""
    ring = plan.keep_in_polygon().exterior
    return PolygonArea.from_shapely(Polygon(ring))


def mission_config(config: AgentConfig, plan: Plan, keep_in: PolygonArea) -> MissionConfig:
    """The plan's mission parameters, then the configuration's `mission:` overrides."""
    known = {f.name for f in dataclasses.fields(MissionConfig)} - {"drone_id", "camera", "keep_in"}
    unknown = sorted(set(config.mission) - known)
    if unknown:
        raise ConfigError(f"unknown mission parameter(s) {unknown}; known: {sorted(known)}")
    try:
        return MissionConfig.from_plan(
            plan.parameters,
            config.sysid,
            keep_in=keep_in,
            wait_for_start=config.wait_for_start,
            **config.mission,
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad mission parameter: {exc}") from None
