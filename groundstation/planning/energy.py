"""The planner's energy model: a drone's flight time and the charge it needs, from a vehicle
profile (`swarmcore.plan.VehicleProfile`, a YAML file in `deploy/vehicles/`), and the split of a
trajectory into sorties that each fit the battery. Pure functions, no I/O but `load_profile`.

A flight is: the take-off climb to the patrol height (`climb_speed_m_s`, `climb_current_a`), the
trajectory (transits and patrol) at its own timing, and the landing (`descent_speed_m_s` down to
`land_slow_below_m`, then `land_speed_m_s`; `descent_current_a`). On the trajectory the current
is linear in the speed between hover (at rest) and cruise (`cruise_current_a` at
`cruise_speed_m_s`), which integrates exactly over a knot interval (speed linear in time) as
T x current(mean speed); a turn on the spot draws `turn_current_a` (hover's by default).

The events allowance: a search mission stops its patrol for every target found. For each
budgeted target a drone may be the finder (one orbit of Phase 2 at the orbit rate, then it waits
for the ring while the recruits come, then the identification hold) or a recruit (flies to the
target and back to where it left its patrol, then the hold): the larger of the two is added,
with D, the way to the target, the smaller of the recruit distance and the area's diameter.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from groundstation.planning.routing import Point
from groundstation.planning.timing import knots_for_path
from swarmcore.errors import PlanError
from swarmcore.plan import EnergyEstimate, Knot, Sortie, Trajectory, VehicleProfile
from swarmcore.yamlfile import read_mapping, validated

DEFAULT_PROFILE = VehicleProfile.model_validate({})
"""ArduCopter SITL's default quad (`deploy/vehicles/arducopter-sitl-quad.yaml`)."""

IDENTIFY_HOLD_S = 10.0
"""The companion's default `identify_hold_s`: how long a ring is held (docs/mission.md), s."""

Route = Callable[[Point, Point], list[Point]]
"""The path between two points in the free space (a straight line when nothing is in the way)."""


def load_profile(path: str | Path) -> VehicleProfile:
    """A vehicle profile from a YAML file; ConfigError (one line) for a bad one."""
    data = read_mapping(path, "vehicle profile")
    return validated(VehicleProfile, data, f"vehicle profile {path}")


def current_a(profile: VehicleProfile, speed_m_s: float) -> float:
    """Current at a horizontal speed: linear from hover (at rest) to cruise, never below the
    smaller of the two (the line is only known between them)."""
    h, c = profile.hover_current_a, profile.cruise_current_a
    return max(min(h, c), h + (c - h) * speed_m_s / profile.cruise_speed_m_s)


@dataclass(frozen=True, slots=True)
class Flight:
    """Time and charge of a stretch of flight; added up stretch by stretch."""

    time_s: float = 0.0
    charge_mah: float = 0.0

    def __add__(self, other: Flight) -> Flight:
        return Flight(self.time_s + other.time_s, self.charge_mah + other.charge_mah)


def _at(time_s: float, current: float) -> Flight:
    return Flight(time_s, current * time_s / 3.6)  # A s -> mAh


def knots_flight(profile: VehicleProfile, knots: list[Knot]) -> Flight:
    """Time and charge along trajectory knots (their own timing)."""
    turn_a = profile.turn_current_a or profile.hover_current_a
    total = Flight()
    for k0, k1 in itertools.pairwise(knots):
        period = k1[0] - k0[0]
        dist = math.dist(k0[1:4], k1[1:4])
        if dist < 1e-6:  # a turn on the spot (or a pause)
            total += _at(period, turn_a)
            continue
        mean = 0.5 * (k0[5] + k1[5]) if k0[5] + k1[5] > 0.0 else dist / period
        total += _at(period, current_a(profile, mean))
    return total


def climb_flight(profile: VehicleProfile, height_m: float) -> Flight:
    """The take-off climb from the ground to `height_m`."""
    return _at(height_m / profile.climb_speed_m_s, profile.climb_current_a)


def landing_flight(profile: VehicleProfile, height_m: float) -> Flight:
    """The landing from `height_m`: fast down to `land_slow_below_m`, then slowly."""
    slow_m = min(height_m, profile.land_slow_below_m)
    time_s = (height_m - slow_m) / profile.descent_speed_m_s + slow_m / profile.land_speed_m_s
    return _at(time_s, profile.descent_current_a)


@dataclass(frozen=True, slots=True)
class EventBudget:
    """What one target costs a drone's flight (see the module docstring)."""

    targets: int = 1
    """Targets budgeted per flight (0: the patrol alone)."""
    reach_m: float = 300.0
    """D: the way to a target, m (the recruit distance, at most the area's diameter)."""
    speed_m_s: float = 5.0
    """Cruise speed to and from the ring, m/s."""
    orbit_s: float = 72.0
    """One Phase 2 orbit, s (2 pi / orbit rate)."""
    orbit_speed_m_s: float = 0.0
    """Speed on the orbit (radius x rate), m/s."""
    hold_s: float = IDENTIFY_HOLD_S


def event_flight(profile: VehicleProfile, budget: EventBudget) -> Flight:
    """The allowance for `budget.targets` targets: the larger of the finder's and a recruit's."""
    if budget.targets <= 0:
        return Flight()
    hover = profile.hover_current_a
    travel_s = budget.reach_m / budget.speed_m_s
    finder = (
        _at(budget.orbit_s, current_a(profile, budget.orbit_speed_m_s))
        + _at(travel_s, hover)
        + _at(budget.hold_s, hover)
    )
    recruit = _at(2.0 * travel_s, current_a(profile, budget.speed_m_s)) + _at(budget.hold_s, hover)
    one = max(finder, recruit, key=lambda f: f.charge_mah)
    return Flight(one.time_s * budget.targets, one.charge_mah * budget.targets)


def estimate(profile: VehicleProfile, flight: Flight, events: Flight) -> EnergyEstimate:
    """The plan's record of a flight (climb, trajectory and landing in `flight`) with `events`."""
    charge = flight.charge_mah + events.charge_mah
    share = charge / profile.capacity_mah
    return EnergyEstimate(
        flight_time_s=round(flight.time_s, 1),
        event_time_s=round(events.time_s, 1),
        charge_mah=round(charge, 1),
        battery_share=round(share, 4),
        fits=share <= 1.0 - profile.reserve_frac,
    )


@dataclass(frozen=True, slots=True)
class SortieContext:
    """What splitting a drone's trajectory into sorties needs besides its knots."""

    profile: VehicleProfile
    height_m: float
    launch: Point
    route: Route
    speed_m_s: float
    accel_m_s2: float
    yaw_rate_rad_s: float
    events: Flight
    patrol_window_s: tuple[float, float]


def transit_flight(ctx: SortieContext, a: Point, b: Point) -> tuple[Flight, list[Point]]:
    """A transit from a to b at the patrol height (timed as the planner times any path)."""
    if math.dist(a, b) < 1e-6:
        return Flight(), [a]
    path = ctx.route(a, b)
    knots, _ = knots_for_path(path, ctx.height_m, ctx.speed_m_s, ctx.accel_m_s2, ctx.yaw_rate_rad_s)
    return knots_flight(ctx.profile, knots), path


BREAK_STEP_S = 5.0
"""Sorties may break the patrol at its stops (corners) and every this many seconds between."""


class _Along:
    """Time and charge along a trajectory from its start to any time, and where it is then."""

    def __init__(self, profile: VehicleProfile, trajectory: Trajectory) -> None:
        self.profile = profile
        self.trajectory = trajectory
        self.knots = trajectory.knots
        self.times = [k[0] for k in self.knots]
        self.cumulative = [Flight()]
        for k0, k1 in itertools.pairwise(self.knots):
            self.cumulative.append(self.cumulative[-1] + knots_flight(profile, [k0, k1]))

    def flight_to(self, t_s: float) -> Flight:
        i = min(max(bisect.bisect_right(self.times, t_s) - 1, 0), len(self.knots) - 1)
        base = self.cumulative[i]
        if i == len(self.knots) - 1 or t_s <= self.times[i]:
            return base
        k0, k1 = self.knots[i], self.knots[i + 1]
        period, tau = k1[0] - k0[0], t_s - k0[0]
        if math.dist(k0[1:4], k1[1:4]) < 1e-6:  # turning on the spot
            return base + _at(tau, self.profile.turn_current_a or self.profile.hover_current_a)
        if k0[5] + k1[5] > 0.0:
            speed_then = k0[5] + (k1[5] - k0[5]) * tau / period
            mean = 0.5 * (k0[5] + speed_then)
        else:
            mean = math.dist(k0[1:4], k1[1:4]) / period
        return base + _at(tau, current_a(self.profile, mean))

    def between(self, t0_s: float, t1_s: float) -> Flight:
        a, b = self.flight_to(t0_s), self.flight_to(t1_s)
        return Flight(b.time_s - a.time_s, b.charge_mah - a.charge_mah)

    def point(self, t_s: float) -> Point:
        (x, y, _, _), _ = self.trajectory.sample(t_s)
        return (x, y)


def _sortie_flight(ctx: SortieContext, along: _Along, t0_s: float, t1_s: float) -> Flight:
    """Climb, the transit to w(t0_s) unless it is the start, the trajectory to w(t1_s), the
    transit back unless it is the end, and the landing (without the events allowance)."""
    flight = climb_flight(ctx.profile, ctx.height_m) + landing_flight(ctx.profile, ctx.height_m)
    flight += along.between(t0_s, t1_s)
    if t0_s > along.times[0]:
        flight += transit_flight(ctx, ctx.launch, along.point(t0_s))[0]
    if t1_s < along.times[-1]:
        flight += transit_flight(ctx, along.point(t1_s), ctx.launch)[0]
    return flight


def _break_times(knots: list[Knot], window_s: tuple[float, float]) -> list[float]:
    """Where a sortie may end: the patrol's stops and every BREAK_STEP_S between (inside the
    patrol window), then the trajectory's end."""
    w0, w1 = window_s
    stops = {k[0] for k in knots if k[5] == 0.0 and w0 < k[0] < w1}
    n = int((w1 - w0) / BREAK_STEP_S)
    grid = {round(w0 + i * BREAK_STEP_S, 4) for i in range(1, n + 1)}
    return [*sorted(t for t in stops | grid if w0 < t < w1), knots[-1][0]]


def split_sorties(ctx: SortieContext, trajectory: Trajectory) -> list[Sortie]:
    """The trajectory split into sorties that each fit the battery with the reserve and the
    events allowance, greedily (each sortie as long as it can be), at the patrol's stops or on its
    legs (every BREAK_STEP_S); PlanError if even BREAK_STEP_S of patrol does not fit with the
    transits."""
    along = _Along(ctx.profile, trajectory)
    knots = trajectory.knots
    usable = ctx.profile.usable_mah - ctx.events.charge_mah
    ends = _break_times(knots, ctx.patrol_window_s)
    sorties: list[Sortie] = []
    start = knots[0][0]
    while start < knots[-1][0]:
        best: tuple[float, Flight] | None = None
        for end in (e for e in ends if e > start):
            flight = _sortie_flight(ctx, along, start, end)
            if flight.charge_mah > usable:
                break
            best = (end, flight)
        if best is None:
            first = _sortie_flight(ctx, along, start, min(e for e in ends if e > start))
            need = (first.charge_mah + ctx.events.charge_mah) / ctx.profile.capacity_mah
            raise PlanError(
                f"cannot split the patrol into sorties that fit the battery: from t = "
                f"{start:.0f} s the shortest sortie needs {100 * need:.0f} % of "
                f"{ctx.profile.capacity_mah:.0f} mAh with its transits and the events allowance, "
                f"more than the {100 * (1 - ctx.profile.reserve_frac):.0f} % usable"
            )
        end, flight = best
        sorties.append(
            Sortie(
                patrol_from_s=start,
                patrol_to_s=end,
                energy=estimate(ctx.profile, flight, ctx.events),
            )
        )
        start = end
    return sorties


def sortie_transits(
    ctx: SortieContext, trajectory: Trajectory, sorties: list[Sortie]
) -> list[list[Point]]:
    """The transit paths the sorties add (launch point to break point and back)."""
    along = _Along(ctx.profile, trajectory)
    legs: list[list[Point]] = []
    for s in sorties:
        if s.patrol_from_s > along.times[0]:
            legs.append(transit_flight(ctx, ctx.launch, along.point(s.patrol_from_s))[1])
        if s.patrol_to_s < along.times[-1]:
            legs.append(transit_flight(ctx, along.point(s.patrol_to_s), ctx.launch)[1])
    return [leg for leg in legs if len(leg) >= 2]


def check_profile_for_plan(profile: VehicleProfile, cruise_speed_m_s: float) -> list[str]:
    """Warnings about using this profile for this plan (empty if none)."""
    if cruise_speed_m_s > profile.cruise_speed_m_s * 1.2:
        return [
            f"the plan's cruise speed {cruise_speed_m_s:g} m/s is beyond the vehicle profile's "
            f"{profile.cruise_speed_m_s:g} m/s: its current is extrapolated (measure the "
            "cruise current at the plan's speed)"
        ]
    return []
