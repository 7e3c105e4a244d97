"""The mission plan (`plan.yaml`): the one format the ground-station planner writes and the
companion reads. (Over 500 lines: the format's documentation lives here with its models.)

A plan is versioned (`format_version`), validated on load (a bad file raises one
`swarmcore.errors.PlanError` naming what is wrong and where) and saved atomically (a temp file in
the same directory, then a rename).

Frames and units: every position is in the mission ENU frame (x east, y north, z up, metres)
about the plan's geodetic `origin` (convert with `swarmcore.geodesy.LocalTangentPlane`); yaw psi
is in radians counter-clockwise from +x (east).

The vertical datum: one for the whole swarm
-------------------------------------------
`origin.alt_m` is the ground elevation at the origin in metres above mean sea level, the datum of
MAVLink's `GLOBAL_POSITION_INT.alt` and `HOME_POSITION.altitude`. The mission frame's z = 0 is
that height, so a drone's z is `alt - origin.alt_m` whatever its home, and heights compare
between drones (collision avoidance does). The geodetic conversion treats `origin.alt_m` and the
vehicle's altitude in the same datum, so the geoid's separation from the ellipsoid cancels.

Every z in the plan (trajectory knots, `altitude_band_m`, `parameters.altitude_m`) is a height
above the plan's ground. `parameters.altitude_reference` says what the companion does with it:
`"launch"` (the only value so far, as QGroundControl's survey does; no terrain following) means
the patrol heights are above each drone's own launch point: a drone whose home is at `home_alt`
(above mean sea level) flies `trajectory.shifted(dz)` and its altitude band shifted by the same
`dz = plan.home_offset_m(home_alt)` = `home_alt - origin.alt_m`. A home more than
`parameters.home_alt_tolerance_m` (25 m by default) above or below the plan's ground is refused
(`home_offset_m` raises `PlanError`): the plan was made for another site, or the ground
altitude was not given (a plan at 0 m, sea level, refuses every real site's home). The mission
frame is a tangent plane: a point r metres from the origin at a given altitude has z lower by
about r^2 / (2 x 6371 km) (0.08 m at 1 km, 2 m at 5 km), so over the area (near the origin) the
drone flies the plan's height above its home's altitude and at a launch point far away slightly
higher above it.

The keep-in
-----------
`keep_in` (top level, mission frame, a simple polygon without holes, open ring) is everything any
drone of the swarm may fly over: the area (its holes filled: the no-fly polygons are separate),
widened by a margin, plus a corridor around every transit leg between a launch point and the
area. Every trajectory point and every launch point lies at least 19 m inside it with the
planner's defaults (20 m margin and corridor half-width; a buffer's round caps are polygons).
`plan.keep_in_polygon()` returns it and `plan.in_keep_in(x_m, y_m)` /
`plan.keep_in_clearance_m(x_m, y_m)` query it; plans written before it existed have none and
get the companion's former hull (regions and start points, convex hull widened by 20 m).

Per drone, keyed by its MAVLink system id:
- `region`: the polygon(s) it patrols (exterior ring and holes, rings given open: the first
  point is not repeated at the end);
- `no_fly`: polygons it must never fly over (the area's holes and the no-fly features);
- `altitude_band_m`: [lowest, highest] height above the plan's ground (see the datum) it may fly
  at while patrolling;
- `start_m`: its launch point (x, y) on the ground: where it takes off and comes back to; in
  plans without launch points the first point of its coverage path;
- `trajectory`: w(t) = (x, y, z, psi) and its derivative: with a launch point, a transit from it
  to the region's entry, the coverage path, and a transit back to it, all at the patrol height;
- `patrol_window_s`: [t_start, t_end] mission times of the coverage part of the trajectory (the
  transits are before and after it); None in plans written before it existed;
- `energy`: the planner's estimate of the whole trajectory flown in one flight (climb,
  trajectory, landing, an allowance for targets): time, charge (mAh), battery share and whether
  it fits with the reserve of the plan's `vehicle` profile; None in older plans;
- `sorties`: empty (one flight), or the trajectory split into flights that each fit the battery
  (`Sortie`: mission times on the trajectory where each starts and ends, and its estimate).

`vehicle` (top level, `VehicleProfile`) is the energy profile the estimates used (capacity,
reserve, currents); None in older plans.

The trajectory representation
-----------------------------
A list of knots `[t_s, x_m, y_m, z_m, psi_rad, speed_m_s]` with strictly increasing times.
Between two knots k and k+1 (duration T = t1 - t0) the drone moves along the straight chord
from p0 to p1 while its speed changes linearly in time from speed0 to speed1 (constant
acceleration): with tau = t - t0, the fraction of the chord travelled is

    f(tau) = (speed0 * tau + (speed1 - speed0) * tau**2 / (2 T)) / ((speed0 + speed1) T / 2)

so position = p0 + f(tau) (p1 - p0), velocity = f'(tau) (p1 - p0); the fraction is normalised so
that the position is exactly p1 at t1 whatever the rounding of the stored numbers (the stored
speeds give the shape of the profile; if both are zero the fraction is linear, tau / T). Yaw
psi is linear in time between knots (knots hold the unwrapped angle so a turn is never taken the
long way round; `sample` returns it wrapped into [-pi, pi)). The derivative is exact.
Before the first knot the pose is the first knot's pose with zero rate; after the last knot,
the last knot's pose with zero rate.

The ground-station planner writes trajectories that stop at every corner: a straight leg is
accelerate / cruise / decelerate (four knots), a corner is a turn on the spot (same
position, yaw changing at a bounded rate). Example: a 40 m leg east at 20 m altitude, cruise
4 m/s, acceleration 1 m/s^2, then a quarter turn to the left (to face north) in 3 s:

    knots:
    - [0.0,   0.0, 0.0, 20.0, 0.0,    0.0]   # start at rest, facing east
    - [4.0,   8.0, 0.0, 20.0, 0.0,    4.0]   # 8 m to reach 4 m/s
    - [10.0, 32.0, 0.0, 20.0, 0.0,    4.0]   # cruise 24 m
    - [14.0, 40.0, 0.0, 20.0, 0.0,    0.0]   # 8 m to stop
    - [17.0, 40.0, 0.0, 20.0, 1.5708, 0.0]   # turn on the spot to face north

`Trajectory.sample(12.0)` gives pose (38.0, 0.0, 20.0, 0.0) and rate (2.0, 0.0, 0.0, 0.0)
(decelerating: 6 m travelled 2 s after the 32 m knot, at 2 m/s).

Digest: `plan_digest(plan)` is the sha256 of a canonical JSON serialisation (sorted keys, no
whitespace, floats as Python's shortest round-trip repr); a plan saved and loaded again has the
same digest. `drone_digest(plan, sysid)` covers the mission header and that drone's part only,
for a drone to acknowledge what it was given.
"""

from __future__ import annotations

import bisect
import hashlib
import itertools
import json
import logging
import math
import os
import tempfile
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from swarmcore.errors import PlanError
from swarmcore.frames import wrap_pi
from swarmcore.geodesy import GeoPoint

logger = logging.getLogger(__name__)

FORMAT_VERSION: Literal[1] = 1

LEGACY_KEEP_IN_MARGIN_M = 20.0
"""Plans written before `keep_in` existed: the keep-in is the convex hull of every region and
start point widened by this much (what the companion computed itself before)."""

Point2 = tuple[float, float]
Knot = tuple[float, float, float, float, float, float]
"""[t_s, x_m, y_m, z_m, psi_rad (unwrapped), speed_m_s]."""

Pose = tuple[float, float, float, float]
"""(x_m, y_m, z_m, psi_rad)."""
PoseRate = tuple[float, float, float, float]
"""(vx_m_s, vy_m_s, vz_m_s, psi_rate_rad_s)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Origin(_Model):
    """The geodetic origin of the mission ENU frame: WGS84 degrees, and `alt_m` the ground
    elevation there in metres above mean sea level (z = 0 of the mission frame; see the module
    docstring)."""

    lat_deg: float = Field(ge=-90.0, le=90.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_m: float = Field(0.0, description="ground elevation at the origin, m above mean sea level")

    def to_geopoint(self) -> GeoPoint:
        return GeoPoint(self.lat_deg, self.lon_deg, self.alt_m)

    @classmethod
    def from_geopoint(cls, point: GeoPoint) -> Origin:
        return cls(lat_deg=point.lat_deg, lon_deg=point.lon_deg, alt_m=point.alt_m)


class MissionParameters(_Model):
    """What the planner used and what the companion needs; defaults are the paper's."""

    altitude_m: float = Field(
        20.0, gt=0.0, description="patrol height above the ground (see altitude_reference), m"
    )
    altitude_reference: Literal["launch"] = Field(
        "launch",
        description=(
            "what the plan's heights are above: 'launch' = each drone's launch point (its home); "
            "no terrain following"
        ),
    )
    home_alt_tolerance_m: float = Field(
        25.0,
        gt=0.0,
        description="a vehicle home further than this above or below origin.alt_m is refused, m",
    )
    camera_fov_deg: float = Field(
        90.0, gt=0.0, lt=180.0, description="camera field of view (square sensor), deg"
    )
    gimbal_pitch_deg: float = Field(
        -90.0, ge=-90.0, le=0.0, description="camera pitch below the horizon; -90 = nadir, deg"
    )
    side_overlap: float = Field(
        0.2, ge=0.0, lt=1.0, description="fraction of the footprint shared by adjacent lanes"
    )
    swath_m: float = Field(
        gt=0.0, description="cross-track footprint width at the altitude (near edge), m"
    )
    lane_spacing_m: float = Field(
        gt=0.0, description="nominal lane spacing = swath (1 - overlap), m"
    )
    cruise_speed_m_s: float = Field(5.0, gt=0.0, description="patrol speed on lanes, m/s")
    max_accel_m_s2: float = Field(1.0, gt=0.0, description="acceleration used in the plan, m/s^2")
    yaw_rate_deg_s: float = Field(30.0, gt=0.0, description="yaw rate of turns on the spot, deg/s")
    sigma_ca_m: float = Field(10.0, gt=0.0, description="collision-avoidance threshold, m")
    orbit_rate_deg_s: float = Field(5.0, gt=0.0, description="Phase 2 orbit angular rate, deg/s")
    orbit_radius_m: float = Field(10.0, gt=0.0, description="Phase 2 orbit radius, m")
    recruit_distance_m: float = Field(
        300.0, gt=0.0, description="teammates within this distance of a target are recruited, m"
    )
    ring_radius_m: float | None = Field(
        None, gt=0.0, description="Phase 3 ring radius, m; None: the companion chooses it"
    )
    confirmation_frames: int = Field(
        5, ge=1, description="successive frames with the target in view that trigger Phase 2"
    )
    camera_frame_rate_hz: float = Field(10.0, gt=0.0, description="detector frame rate, Hz")


class PolygonENU(_Model):
    """A polygon in mission ENU metres: open rings (the first point is not repeated)."""

    exterior: list[Point2] = Field(min_length=3)
    holes: list[Annotated[list[Point2], Field(min_length=3)]] = Field(default_factory=list)

    def as_shapely(self) -> Any:
        """This polygon as a shapely Polygon (shapely is imported only here)."""
        from shapely.geometry import Polygon

        return Polygon(self.exterior, self.holes)


class Metrics(_Model):
    """Plan quality figures for one drone (informative: the companion does not need them)."""

    area_m2: float
    path_length_m: float = Field(description="whole trajectory, entry leg included")
    entry_length_m: float = Field(description="transit from the start point to the first lane")
    return_length_m: float = Field(
        0.0, description="transit from the last lane back to the start point"
    )
    turns: int = Field(description="corners where the drone stops and turns")
    flight_time_s: float
    covered_fraction: float = Field(description="share of the region inside the footprint")
    path_ratio: float = Field(
        description="coverage path length (transits excluded) / (area / lane spacing)"
    )


class VehicleProfile(_Model):
    """A vehicle's energy figures (`deploy/vehicles/*.yaml`): what the planner's energy model
    (`groundstation.planning.energy`) needs. The defaults are ArduCopter SITL's default quad
    (3300 mAh `BATT_CAPACITY`; the currents measured on its SITL, docs/stub.md "Battery": 28.1 A
    hover, 28.3 A at 5 m/s, 29.9 A climbing at 2 m/s (30.4 A at 2.5 m/s), 27.4 A descending) and
    its default climb and landing speeds (`WPNAV_SPEED_UP`, `WPNAV_SPEED_DN`, `LAND_SPEED`,
    `LAND_ALT_LOW`)."""

    name: str = Field("arducopter-sitl-quad", min_length=1)
    capacity_mah: float = Field(3300.0, gt=0.0, description="battery capacity, mAh")
    reserve_frac: float = Field(
        0.2, ge=0.0, lt=1.0, description="share of the capacity kept in reserve on landing"
    )
    hover_current_a: float = Field(28.1, gt=0.0, description="current in hover, A")
    cruise_current_a: float = Field(28.3, gt=0.0, description="current at cruise_speed_m_s, A")
    cruise_speed_m_s: float = Field(
        5.0, gt=0.0, description="the speed cruise_current_a was measured at, m/s"
    )
    climb_current_a: float = Field(30.4, gt=0.0, description="current while climbing, A")
    climb_speed_m_s: float = Field(2.5, gt=0.0, description="take-off climb rate, m/s")
    descent_current_a: float = Field(27.4, gt=0.0, description="current while descending, A")
    descent_speed_m_s: float = Field(
        1.5, gt=0.0, description="landing descent rate above land_slow_below_m, m/s"
    )
    land_speed_m_s: float = Field(
        0.5, gt=0.0, description="final landing descent rate below land_slow_below_m, m/s"
    )
    land_slow_below_m: float = Field(
        10.0, ge=0.0, description="height below which the landing slows to land_speed_m_s, m"
    )
    turn_current_a: float | None = Field(
        None, gt=0.0, description="current while turning on the spot, A; None: hover_current_a"
    )

    @property
    def usable_mah(self) -> float:
        """What a flight may use: the capacity less the reserve."""
        return self.capacity_mah * (1.0 - self.reserve_frac)


class EnergyEstimate(_Model):
    """A flight's time and charge from the planner's energy model (informative: the companion
    measures its own consumption). `flight_time_s` is take-off climb + trajectory + landing;
    `event_time_s` the allowance for the targets budgeted (Phase 2 and 3 detours), included in
    `charge_mah`; `fits`: battery_share <= 1 - reserve_frac of the plan's vehicle profile."""

    flight_time_s: float = Field(ge=0.0)
    event_time_s: float = Field(0.0, ge=0.0)
    charge_mah: float = Field(ge=0.0)
    battery_share: float = Field(ge=0.0, description="charge_mah / capacity_mah")
    fits: bool


class Sortie(_Model):
    """One flight of a drone whose patrol is split to fit its battery: take off, fly to
    w(patrol_from_s), follow the trajectory to w(patrol_to_s), fly back to the launch point and
    land (then a battery swap). The first sortie starts at the trajectory's start (its transit
    out), the last ends at its end (its transit back); the others fly straight between the launch
    point and the break point (round a no-fly zone where one is in the way), inside the keep-in."""

    patrol_from_s: float = Field(description="mission time on the trajectory where it starts, s")
    patrol_to_s: float = Field(description="mission time on the trajectory where it ends, s")
    energy: EnergyEstimate

    @model_validator(mode="after")
    def _check_times(self) -> Sortie:
        if not self.patrol_from_s < self.patrol_to_s:
            raise ValueError(
                f"sortie from {self.patrol_from_s} s does not end after it ({self.patrol_to_s} s)"
            )
        return self


class Trajectory(_Model):
    """w(t) as knots; see the module docstring for the exact semantics."""

    knots: list[Knot] = Field(min_length=1)

    _times: list[float] = PrivateAttr(default_factory=list)

    @field_validator("knots")
    @classmethod
    def _check_knots(cls, knots: list[Knot]) -> list[Knot]:
        for i, knot in enumerate(knots):
            if knot[5] < 0.0:
                raise ValueError(f"knot {i} has a negative speed")
            if i and knot[0] <= knots[i - 1][0]:
                raise ValueError(f"knot {i}: time {knot[0]} does not increase")
        return knots

    def model_post_init(self, context: Any, /) -> None:
        self._times = [k[0] for k in self.knots]

    @property
    def start_time_s(self) -> float:
        return self.knots[0][0]

    @property
    def end_time_s(self) -> float:
        return self.knots[-1][0]

    @property
    def duration_s(self) -> float:
        return self.end_time_s - self.start_time_s

    def sample(self, t_s: float) -> tuple[Pose, PoseRate]:
        """(pose, pose rate) at mission time `t_s`; held still outside the knots' time span."""
        knots = self.knots
        if t_s <= knots[0][0] or len(knots) == 1:
            k = knots[0] if t_s <= knots[0][0] else knots[-1]
            return (k[1], k[2], k[3], wrap_pi(k[4])), (0.0, 0.0, 0.0, 0.0)
        if t_s >= knots[-1][0]:
            k = knots[-1]
            return (k[1], k[2], k[3], wrap_pi(k[4])), (0.0, 0.0, 0.0, 0.0)
        i = bisect.bisect_right(self._times, t_s) - 1
        return _segment_sample(knots[i], knots[i + 1], t_s)

    def length_m(self) -> float:
        """Length of the path in space (turns on the spot add nothing)."""
        return sum(math.dist(a[1:4], b[1:4]) for a, b in itertools.pairwise(self.knots))

    def shifted(self, dz_m: float) -> Trajectory:
        """The same trajectory `dz_m` metres higher (every knot's z + dz_m; times, x, y, yaw and
        speeds unchanged, so the derivative is unchanged). The companion flies
        `shifted(plan.home_offset_m(home_alt_m))`: the plan's heights above its own launch point."""
        if not math.isfinite(dz_m):
            raise PlanError(f"cannot shift a trajectory by {dz_m} m")
        return Trajectory(
            knots=[(t, x, y, z + dz_m, psi, speed) for t, x, y, z, psi, speed in self.knots]
        )


def _segment_sample(k0: Knot, k1: Knot, t_s: float) -> tuple[Pose, PoseRate]:
    t0, x0, y0, z0, psi0, s0 = k0
    t1, x1, y1, z1, psi1, s1 = k1
    period = t1 - t0
    tau = t_s - t0
    mean = 0.5 * (s0 + s1)
    if mean > 0.0:
        frac = (s0 * tau + (s1 - s0) * tau * tau / (2.0 * period)) / (mean * period)
        frac_rate = (s0 + (s1 - s0) * tau / period) / (mean * period)
    else:
        frac = tau / period
        frac_rate = 1.0 / period
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    psi_rate = (psi1 - psi0) / period
    pose = (x0 + frac * dx, y0 + frac * dy, z0 + frac * dz, wrap_pi(psi0 + psi_rate * tau))
    rate = (frac_rate * dx, frac_rate * dy, frac_rate * dz, psi_rate)
    return pose, rate


class DronePlan(_Model):
    """One drone's part of the plan."""

    sysid: int = Field(ge=1, le=255, description="MAVLink system id")
    region: list[PolygonENU] = Field(min_length=1)
    no_fly: list[PolygonENU] = Field(default_factory=list)
    altitude_band_m: tuple[float, float]
    start_m: Point2
    trajectory: Trajectory
    patrol_window_s: tuple[float, float] | None = Field(
        None,
        description=(
            "[t_start, t_end] of the coverage part of the trajectory, s; before it the transit "
            "from the launch point, after it the transit back; None in older plans"
        ),
    )
    metrics: Metrics | None = None
    energy: EnergyEstimate | None = Field(
        None, description="the whole trajectory flown in one flight; None in older plans"
    )
    sorties: list[Sortie] = Field(
        default_factory=list,
        description="the trajectory split into flights that fit the battery; empty: one flight",
    )

    @model_validator(mode="after")
    def _check_band(self) -> DronePlan:
        low, high = self.altitude_band_m
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high):
            raise ValueError(f"altitude band {list(self.altitude_band_m)} is not 0 <= low <= high")
        if self.patrol_window_s is not None:
            t0, t1 = self.patrol_window_s
            traj = self.trajectory
            if not traj.start_time_s <= t0 <= t1 <= traj.end_time_s:
                raise ValueError(
                    f"patrol window {list(self.patrol_window_s)} is not inside the trajectory's "
                    f"[{traj.start_time_s}, {traj.end_time_s}]"
                )
        if self.sorties:
            traj = self.trajectory
            ends = [traj.start_time_s] + [s.patrol_to_s for s in self.sorties]
            starts = [s.patrol_from_s for s in self.sorties] + [traj.end_time_s]
            if any(abs(a - b) > 1e-3 for a, b in zip(ends, starts, strict=True)):
                raise ValueError(
                    "sorties must follow each other from the trajectory's start to its end"
                )
        return self


class Plan(_Model):
    """A whole mission plan (see the module docstring)."""

    format_version: Literal[1] = FORMAT_VERSION
    mission_id: str = Field(min_length=1)
    origin: Origin
    parameters: MissionParameters
    keep_in: PolygonENU | None = Field(
        None,
        description=(
            "everything the swarm may fly over, mission ENU metres, no holes (see the module "
            "docstring); None in plans written before it existed"
        ),
    )
    vehicle: VehicleProfile | None = Field(
        None,
        description="the vehicle profile the drones' energy estimates used; None in older plans",
    )
    ground_station_key: str | None = Field(
        default=None,
        pattern=r"^[0-9a-f]{64}$",
        description=(
            "the ground station's Ed25519 public key (hex, swarmcore.auth): a companion trusts "
            "it for plan offers and commands; not part of the digests"
        ),
    )
    node_keys: dict[int, Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]] | None = Field(
        default=None,
        description=(
            "every node's X25519 public key (hex, swarmcore.nodeauth; 0 = the ground station): "
            "what drones publish is checked against them; added by distribute; not part of the "
            "digests"
        ),
    )
    drones: dict[int, DronePlan] = Field(min_length=1)

    @model_validator(mode="after")
    def _check_keys(self) -> Plan:
        for key, drone in self.drones.items():
            if key != drone.sysid:
                raise ValueError(f"drone key {key} differs from its sysid {drone.sysid}")
        if self.keep_in is not None:
            if self.keep_in.holes:
                raise ValueError("keep_in must be a polygon without holes")
            if not self.keep_in.as_shapely().is_valid:
                raise ValueError("keep_in is not a valid simple polygon")
        return self

    def keep_in_polygon(self) -> PolygonENU:
        """The swarm's keep-in: the stored one, or for a plan written before it existed the convex
        hull of every region and start point widened by `LEGACY_KEEP_IN_MARGIN_M`."""
        if self.keep_in is not None:
            return self.keep_in
        from shapely import MultiPoint, union_all
        from shapely.geometry import Polygon

        shapes: list[Any] = [p.as_shapely() for d in self.drones.values() for p in d.region]
        shapes.append(MultiPoint([d.start_m for d in self.drones.values()]))
        hull = union_all(shapes).convex_hull.buffer(LEGACY_KEEP_IN_MARGIN_M, join_style="mitre")
        assert isinstance(hull, Polygon)
        ring = list(hull.exterior.coords)[:-1]
        return PolygonENU(exterior=[(float(x), float(y)) for x, y, *_ in ring])

    def keep_in_clearance_m(self, x_m: float, y_m: float) -> float:
        """Signed distance (m) of the mission-frame point (x_m, y_m) from the keep-in's edge:
        positive inside (how far in), negative outside (how far out)."""
        from shapely.geometry import Point

        poly = self.keep_in_polygon().as_shapely()
        point = Point(x_m, y_m)
        distance = float(poly.exterior.distance(point))
        return distance if poly.covers(point) else -distance

    def in_keep_in(self, x_m: float, y_m: float) -> bool:
        """Whether the mission-frame point (x_m, y_m) is inside the keep-in (its edge included):
        a home outside it is outside everything the drone may fly."""
        return self.keep_in_clearance_m(x_m, y_m) >= 0.0

    def home_offset_m(self, home_alt_m: float) -> float:
        """dz = home_alt_m - origin.alt_m for a vehicle whose home is `home_alt_m` metres above
        mean sea level: the shift of its trajectory and altitude band (altitude_reference
        'launch'). PlanError (one line) if the home is further than `home_alt_tolerance_m` from
        the plan's ground or not a finite number."""
        if not math.isfinite(home_alt_m):
            raise PlanError(f"vehicle home altitude {home_alt_m} is not a number")
        dz = home_alt_m - self.origin.alt_m
        tolerance = self.parameters.home_alt_tolerance_m
        if abs(dz) > tolerance:
            where = "above" if dz > 0 else "below"
            raise PlanError(
                f"vehicle home at {home_alt_m:.1f} m above sea level is {abs(dz):.1f} m {where} "
                f"the plan's ground ({self.origin.alt_m:.1f} m; tolerance {tolerance:g} m): "
                "re-plan with the site's --ground-alt-m"
            )
        return dz

    def drone(self, sysid: int) -> DronePlan:
        """This drone's plan; PlanError if the plan has none for it."""
        try:
            return self.drones[sysid]
        except KeyError:
            raise PlanError(
                f"plan {self.mission_id!r} has no drone {sysid} (has {sorted(self.drones)})"
            ) from None


def _canonical_json(data: Any) -> bytes:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def plan_digest(plan: Plan) -> str:
    """sha256 (hex) of the plan's canonical serialisation."""
    data = plan.model_dump(mode="json", exclude={"ground_station_key", "node_keys"})
    return hashlib.sha256(_canonical_json(data)).hexdigest()


def drone_digest(plan: Plan, sysid: int) -> str:
    """sha256 (hex) of the mission header plus one drone's part (what that drone acknowledges)."""
    data = plan.model_dump(mode="json", exclude={"drones", "ground_station_key", "node_keys"})
    data["drone"] = plan.drone(sysid).model_dump(mode="json")
    return hashlib.sha256(_canonical_json(data)).hexdigest()


def plan_to_yaml(plan: Plan) -> str:
    """The plan as YAML text: block style for structure, flow style for points and knots."""
    data = plan.model_dump(mode="json")
    data["drones"] = {int(k): v for k, v in data["drones"].items()}  # sysids stay integers
    if data.get("node_keys") is not None:
        data["node_keys"] = {int(k): v for k, v in data["node_keys"].items()}
    return yaml.dump(
        data,
        Dumper=_PlanDumper,
        sort_keys=False,
        default_flow_style=False,
        width=120,
    )


# libyaml's C emitter and parser where the machine has them (a large plan: seconds, not tens).
_SafeDumper: type[yaml.SafeDumper] = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_SafeLoader: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _PlanDumper(_SafeDumper):  # type: ignore[valid-type,misc]
    """Writes lists of numbers on one line (points, knots), everything else in block style."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, int | float) and not isinstance(v, bool) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_PlanDumper.add_representer(list, _represent_list)


def save_plan(plan: Plan, path: str | Path) -> None:
    """Write the plan to `path` atomically (a temp file beside it, then a rename)."""
    path = Path(path)
    text = plan_to_yaml(plan)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as tmp:
            tmp.write(text)
            tmp.flush()
            os.fsync(tmp.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    logger.debug("saved plan %s (%d drones) to %s", plan.mission_id, len(plan.drones), path)


def plan_from_yaml(text: str, source: str = "<plan>") -> Plan:
    """Parse and validate plan YAML; PlanError (one line: what and where) if it is not a plan."""
    try:
        data = yaml.load(text, Loader=_SafeLoader)  # a safe loader (C or Python)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source
        problem = getattr(exc, "problem", None) or "not valid YAML"
        raise PlanError(f"plan is not valid YAML: {problem}", where) from None
    if not isinstance(data, dict):
        raise PlanError("plan must be a YAML mapping", source)
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise PlanError(
            f"unsupported plan format_version {version!r} (this software reads {FORMAT_VERSION})",
            source,
        )
    try:
        return Plan.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "top level"
        more = f" (+{exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise PlanError(f"invalid plan: {err['msg']}{more}", f"{source}: {loc}") from None


def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan.yaml; PlanError (one line: what and where) on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanError(f"cannot read plan: {exc.strerror or exc}", str(path)) from None
    except UnicodeDecodeError:
        raise PlanError("plan is not UTF-8 text", str(path)) from None
    return plan_from_yaml(text, str(path))
