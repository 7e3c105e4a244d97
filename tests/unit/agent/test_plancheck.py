"""companion.plancheck: plans from the real planner pass; each kind of bad plan is refused with
its reason (one line)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from companion.motion import DEFAULT_ENVELOPE, VelocityEnvelope
from companion.plancheck import (
    MAX_ORIGIN_DISTANCE_M,
    MIN_PATROL_HEIGHT_M,
    REFUSAL_MAX_CHARS,
    check_plan,
    refusal_text,
)
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.plan import DronePlan, Knot, Plan, PolygonENU, Trajectory
from tests.support.plans import make_plan

LAUNCH_M = (-40.0, -30.0)


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> Plan:
    """Two drones over a 120 m x 60 m field, drone 1 launched south-west of it (transits)."""
    work = tmp_path_factory.mktemp("plancheck")
    return make_plan(Path(work), drones=2, launch_m=[LAUNCH_M, (160.0, -30.0)])


def with_entry(plan: Plan, **update: object) -> Plan:
    """The plan with drone 1's entry altered (no validation: a plan built in code)."""
    entry = plan.drones[1].model_copy(update=update)
    return plan.model_copy(update={"drones": {**plan.drones, 1: entry}})


def with_knots(plan: Plan, knots: list[Knot]) -> Plan:
    return with_entry(plan, trajectory=Trajectory.model_construct(knots=knots))


def knots(plan: Plan) -> list[Knot]:
    return list(plan.drones[1].trajectory.knots)


def coverage_index(plan: Plan) -> int:
    """A knot in the middle of drone 1's coverage path."""
    window = plan.drones[1].patrol_window_s
    assert window is not None
    middle_s = 0.5 * (window[0] + window[1])
    return next(i for i, k in enumerate(knots(plan)) if k[0] >= middle_s)


def only(reasons: list[str], pattern: str) -> str:
    """The one reason matching `pattern` (and every reason is one line)."""
    assert all("\n" not in r for r in reasons), reasons
    matching = [r for r in reasons if re.search(pattern, r)]
    assert len(matching) == 1, reasons
    return matching[0]


def test_the_planners_plans_pass(plan: Plan) -> None:
    entry = plan.drones[1]
    assert entry.patrol_window_s is not None and entry.patrol_window_s[0] > 0.0  # has transits
    for sysid in plan.drones:
        assert check_plan(plan, sysid, DEFAULT_ENVELOPE) == []
    home = LocalTangentPlane(plan.origin.to_geopoint()).to_geodetic(*LAUNCH_M, 0.0)
    assert check_plan(plan, 1, DEFAULT_ENVELOPE, home=home) == []
    assert check_plan(plan, 1, DEFAULT_ENVELOPE, home=LAUNCH_M) == []


def test_a_plan_without_a_keep_in_is_checked_against_its_hull(plan: Plan) -> None:
    assert check_plan(plan.model_copy(update={"keep_in": None}), 1, DEFAULT_ENVELOPE) == []


def test_a_drone_without_an_entry_is_refused(plan: Plan) -> None:
    assert check_plan(plan, 7, DEFAULT_ENVELOPE) == ["plan 'test' has no drone 7 (has [1, 2])"]


@pytest.mark.parametrize("where", ["knot", "origin", "parameters", "keep_in", "other drone"])
def test_a_non_finite_number_anywhere_refuses_the_plan(plan: Plan, where: str) -> None:
    nan = math.nan
    if where == "knot":
        bad = knots(plan)
        bad[3] = (bad[3][0], bad[3][1], nan, *bad[3][3:])
        altered = with_knots(plan, bad)
        path = "plan.drones.1.trajectory.knots.3.2"
    elif where == "origin":
        altered = plan.model_copy(
            update={"origin": plan.origin.model_copy(update={"lat_deg": nan})})
        path = "plan.origin.lat_deg"
    elif where == "parameters":
        altered = plan.model_copy(update={
            "parameters": plan.parameters.model_copy(update={"cruise_speed_m_s": math.inf})})
        path = "plan.parameters.cruise_speed_m_s"
    elif where == "keep_in":
        assert plan.keep_in is not None
        ring = list(plan.keep_in.exterior)
        ring[0] = (nan, ring[0][1])
        altered = plan.model_copy(update={"keep_in": PolygonENU.model_construct(exterior=ring)})
        path = "plan.keep_in.exterior.0.0"
    else:
        other = plan.drones[2].model_copy(update={"altitude_band_m": (nan, 25.0)})
        altered = plan.model_copy(update={"drones": {**plan.drones, 2: other}})
        path = "plan.drones.2.altitude_band_m.0"
    assert check_plan(altered, 1, DEFAULT_ENVELOPE) == [f"{path} is not a finite number"]


def test_knots_out_of_order_or_with_a_negative_speed_are_refused(plan: Plan) -> None:
    late = knots(plan)
    late[4] = (late[3][0], *late[4][1:])
    assert check_plan(with_knots(plan, late), 1, DEFAULT_ENVELOPE) == [
        f"trajectory knot 4: time {late[3][0]:.3f} s does not increase"]
    backwards = knots(plan)
    backwards[2] = (*backwards[2][:5], -1.0)
    assert check_plan(with_knots(plan, backwards), 1, DEFAULT_ENVELOPE) == [
        "trajectory knot 2: negative speed -1.0 m/s"]


def test_cruise_speed_above_the_envelope(plan: Plan) -> None:
    params = plan.parameters.model_copy(update={"cruise_speed_m_s": 9.0})
    reasons = check_plan(plan.model_copy(update={"parameters": params}), 1, DEFAULT_ENVELOPE)
    assert reasons == ["cruise speed 9.0 m/s above the envelope's 8.0 m/s"]


def test_orbit_speed_above_the_envelope(plan: Plan) -> None:
    params = plan.parameters.model_copy(update={"orbit_radius_m": 100.0})  # 5 deg/s: 8.7 m/s
    reasons = check_plan(plan.model_copy(update={"parameters": params}), 1, DEFAULT_ENVELOPE)
    assert reasons == ["orbit speed 8.7 m/s (radius x rate) above the envelope's 8.0 m/s"]


def top_speed_m_s(plan: Plan, part: str) -> float:
    """The highest stored knot speed of drone 1's coverage path or transit out."""
    window = plan.drones[1].patrol_window_s
    assert window is not None
    inside = (lambda t: window[0] <= t <= window[1]) if part == "coverage" else (
        lambda t: t <= window[0])
    return max(k[5] for k in knots(plan) if inside(k[0]))


def test_a_trajectory_flown_twice_as_fast_exceeds_speed_and_yaw_rate(plan: Plan) -> None:
    fast = [(t / 2.0, x, y, z, psi, speed * 2.0) for t, x, y, z, psi, speed in knots(plan)]
    window = plan.drones[1].patrol_window_s
    assert window is not None
    altered = with_entry(plan, trajectory=Trajectory(knots=fast),
                         patrol_window_s=(window[0] / 2.0, window[1] / 2.0))
    reasons = check_plan(altered, 1, DEFAULT_ENVELOPE)
    coverage_m_s = 2.0 * top_speed_m_s(plan, "coverage")
    transit_m_s = 2.0 * top_speed_m_s(plan, "transit")
    assert coverage_m_s > 8.0 and transit_m_s > 8.0
    speed = only(reasons, r"^coverage path speed")
    assert re.fullmatch(
        rf"coverage path speed {coverage_m_s:.1f} m/s above the envelope's 8\.0 m/s "
        r"\(knots \d+-\d+, t [\d.]+-[\d.]+ s\) \(and \d+ more segments\)", speed), speed
    assert only(reasons, r"^transit out speed").startswith(
        f"transit out speed {transit_m_s:.1f} m/s above the envelope's 8.0 m/s")
    # Turns on the spot at 30 deg/s, now 60 deg/s, against 1 rad/s (57.3 deg/s).
    assert only(reasons, r"^coverage path yaw rate").startswith(
        "coverage path yaw rate 60.0 deg/s above the envelope's 57.3 deg/s")


def test_a_slower_envelope_refuses_the_plans_speeds(plan: Plan) -> None:
    slow = VelocityEnvelope(max_horizontal_m_s=4.0)
    reasons = check_plan(plan, 1, slow)
    assert only(reasons, r"^cruise speed") == "cruise speed 5.0 m/s above the envelope's 4.0 m/s"
    assert only(reasons, r"^coverage path speed").startswith(
        f"coverage path speed {top_speed_m_s(plan, 'coverage'):.1f} m/s above the envelope's "
        "4.0 m/s")


def test_climb_and_descent_above_the_envelope(plan: Plan) -> None:
    # Every other knot of the coverage 4 m up: within the band (15-25 m), too steep for an
    # envelope of 1 m/s up and 0.5 m/s down.
    window = plan.drones[1].patrol_window_s
    assert window is not None
    bumpy = [(t, x, y, z + 4.0 if i % 2 and window[0] < t < window[1] else z, psi, s)
             for i, (t, x, y, z, psi, s) in enumerate(knots(plan))]
    gentle = VelocityEnvelope(max_up_m_s=1.0, max_down_m_s=0.5)
    assert check_plan(plan, 1, gentle) == []
    reasons = check_plan(with_knots(plan, bumpy), 1, gentle)
    assert only(reasons, r"^coverage path climb").startswith("coverage path climb ")
    assert "above the envelope's 1.0 m/s" in only(reasons, r"climb")
    assert "above the envelope's 0.5 m/s" in only(reasons, r"descent")
    assert not [r for r in reasons if "height" in r]


def test_a_trajectory_above_the_band(plan: Plan) -> None:
    high = with_entry(plan, trajectory=plan.drones[1].trajectory.shifted(10.0))  # 30 m
    reasons = check_plan(high, 1, DEFAULT_ENVELOPE)
    count = len(knots(plan))
    assert reasons == [
        f"trajectory height 30.0 m above the altitude band's 25.0 m (knot 0, t 0.0 s; "
        f"{count} knots)"
    ]


def test_a_trajectory_below_the_band(plan: Plan) -> None:
    low = knots(plan)
    i = coverage_index(plan)
    low[i] = (*low[i][:3], 12.0, *low[i][4:])
    reasons = check_plan(with_knots(plan, low), 1, DEFAULT_ENVELOPE)
    assert only(reasons, "height") == (
        f"trajectory height 12.0 m below the altitude band's 15.0 m (knot {i}, "
        f"t {low[i][0]:.1f} s; 1 knot)"
    )


def test_a_trajectory_below_the_floor_even_inside_its_band(plan: Plan) -> None:
    entry = plan.drones[1]
    altered = with_entry(plan, altitude_band_m=(0.0, 25.0),
                         trajectory=entry.trajectory.shifted(3.0 - 20.0))  # 3 m
    reasons = check_plan(altered, 1, DEFAULT_ENVELOPE)
    assert reasons == [
        f"trajectory height 3.0 m below the floor of {MIN_PATROL_HEIGHT_M:.1f} m above the launch "
        f"point (knot 0, t 0.0 s; {len(knots(plan))} knots)"
    ]


def test_a_lane_outside_the_keep_in(plan: Plan) -> None:
    out = knots(plan)
    i = coverage_index(plan)
    out[i] = (out[i][0], out[i][1], out[i][2] + 150.0, *out[i][3:])  # 150 m north
    expected_m = -plan.keep_in_clearance_m(out[i][1], out[i][2])
    assert expected_m > 50.0
    reasons = check_plan(with_knots(plan, out), 1, DEFAULT_ENVELOPE)
    keep_in = only(reasons, "keep-in")
    assert keep_in.startswith(f"coverage path leaves the keep-in by {expected_m:.1f} m (knots ")
    assert keep_in.endswith("(and 1 more segment)")  # the segments in and out of that knot


def test_a_transit_outside_the_keep_in(plan: Plan) -> None:
    out = knots(plan)
    t, x, y, *rest = out[1]  # on the way from the launch point
    out[1] = (t, x - 100.0, y, *rest)
    reasons = check_plan(with_knots(plan, out), 1, DEFAULT_ENVELOPE)
    assert only(reasons, "keep-in").startswith("transit out leaves the keep-in by ")
    assert only(reasons, "speed").startswith("transit out speed ")  # 100 m further, same time


def test_a_region_outside_the_keep_in(plan: Plan) -> None:
    region = plan.drones[1].region[0]
    moved = PolygonENU(exterior=[(x + 500.0, y) for x, y in region.exterior])
    reasons = check_plan(with_entry(plan, region=[moved]), 1, DEFAULT_ENVELOPE)
    far_x_m = max(x for x, _ in moved.exterior)
    far_y_m = max(y for _, y in moved.exterior)
    expected_m = -plan.keep_in_clearance_m(far_x_m, far_y_m)
    assert reasons == [f"region 1 leaves the keep-in by {expected_m:.1f} m"]


def test_a_launch_point_outside_the_keep_in(plan: Plan) -> None:
    start = (LAUNCH_M[0], LAUNCH_M[1] - 200.0)
    expected_m = -plan.keep_in_clearance_m(*start)
    reasons = check_plan(with_entry(plan, start_m=start), 1, DEFAULT_ENVELOPE)
    assert reasons == [f"launch point (-40.0, -230.0) is {expected_m:.1f} m outside the keep-in"]


@pytest.mark.parametrize("distance_km", [2.0, 10.0])
def test_the_origin_within_a_few_km_of_the_home(plan: Plan, distance_km: float) -> None:
    home = LocalTangentPlane(plan.origin.to_geopoint()).to_geodetic(0.0, distance_km * 1e3, 0.0)
    reasons = check_plan(plan, 1, DEFAULT_ENVELOPE, home=home)
    if distance_km * 1e3 <= MAX_ORIGIN_DISTANCE_M:
        assert reasons == []
    else:
        assert reasons == [
            "the plan's origin is 10.0 km from the vehicle's home (at most 5 km): a plan for "
            "another site"
        ]
    mission_frame = check_plan(plan, 1, DEFAULT_ENVELOPE, home=(distance_km * 1e3, 0.0))
    assert mission_frame == reasons


def test_reasons_name_every_fault(plan: Plan) -> None:
    params = plan.parameters.model_copy(update={"cruise_speed_m_s": 9.0})
    altered = with_entry(plan.model_copy(update={"parameters": params}),
                         trajectory=plan.drones[1].trajectory.shifted(10.0),
                         start_m=(LAUNCH_M[0], LAUNCH_M[1] - 200.0))
    reasons = check_plan(altered, 1, DEFAULT_ENVELOPE)
    assert [r.split(" ")[0:2] for r in reasons] == [
        ["trajectory", "height"], ["cruise", "speed"], ["launch", "point"]]


def test_the_refusal_text_fits_a_plan_ack() -> None:
    assert refusal_text(["a", "b"]) == "plan refused: a; b"
    long = refusal_text([f"reason {i} " + "x" * 80 for i in range(10)])
    assert len(long) == REFUSAL_MAX_CHARS and long.endswith("...")


def test_a_hover_or_a_turn_on_the_spot_outside_the_keep_in(plan: Plan) -> None:
    entry: DronePlan = plan.drones[1]
    x_m, y_m = entry.start_m
    hover = with_entry(plan, trajectory=Trajectory(knots=[(0.0, x_m, y_m, 20.0, 0.0, 0.0)]),
                       patrol_window_s=None)
    assert check_plan(hover, 1, DEFAULT_ENVELOPE) == []
    far_y_m = y_m - 300.0
    expected_m = -plan.keep_in_clearance_m(x_m, far_y_m)
    away = with_entry(plan, trajectory=Trajectory(knots=[(0.0, x_m, far_y_m, 20.0, 0.0, 0.0)]),
                      patrol_window_s=None)
    assert check_plan(away, 1, DEFAULT_ENVELOPE) == [
        f"trajectory is {expected_m:.1f} m outside the keep-in"]
    turn = [(0.0, x_m, far_y_m, 20.0, 0.0, 0.0), (3.0, x_m, far_y_m, 20.0, 1.5, 0.0)]
    turning = with_entry(plan, trajectory=Trajectory(knots=turn), patrol_window_s=None)
    assert check_plan(turning, 1, DEFAULT_ENVELOPE) == [
        f"trajectory leaves the keep-in by {expected_m:.1f} m (knots 0-1, t 0.0-3.0 s)"]
