"""Launch points outside the area: transits out and back, timed; the keep-in; bad launch inputs."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon, box

from groundstation.cli import main
from groundstation.planning.planner import PlanOptions, PlanResult, plan_local
from swarmcore.errors import PlanError
from swarmcore.geodesy import GeoPoint
from swarmcore.plan import load_plan

from .helpers import in_interior_length, max_step_speed, path_line, sampled_footprint
from .test_bad_inputs import FIELD, LAT0, LON0, M_PER_DEG_LAT, M_PER_DEG_LON, fc, polygon, rect_m
from .test_bad_inputs import run_bad as run_bad_cli

ORIGIN = GeoPoint(42.63, 13.29, 950.0)
AREA = box(0.0, 0.0, 600.0, 100.0)
LAUNCH_300_M_SOUTH = (300.0, -300.0)


def _plan(
    starts: list[tuple[float, float]] | None, no_fly: list[Polygon] | None = None
) -> PlanResult:
    return plan_local(AREA, no_fly or [], 3, ORIGIN, PlanOptions(), starts)


def _times(knots: Sequence[Sequence[float]], step_s: float = 1.0) -> list[float]:
    t0, t1 = knots[0][0], knots[-1][0]
    return [*np.arange(t0, t1, step_s).tolist(), *(k[0] for k in knots)]


def _lat_lon(x_m: float, y_m: float) -> str:
    """'LAT,LON' of a point in metres east/north of the test area's south-west corner."""
    return f"{LAT0 + y_m / M_PER_DEG_LAT:.7f},{LON0 + x_m / M_PER_DEG_LON:.7f}"


def test_launch_300_m_outside_transits_out_and_back_at_patrol_height() -> None:
    result = _plan([LAUNCH_300_M_SOUTH] * 3)
    speed = result.plan.parameters.cruise_speed_m_s
    for d in result.drones:
        drone = result.plan.drones[d.sysid]
        traj = drone.trajectory
        assert drone.start_m == pytest.approx(LAUNCH_300_M_SOUTH)
        first, last = traj.knots[0], traj.knots[-1]
        assert first[1:4] == pytest.approx((*LAUNCH_300_M_SOUTH, 20.0))  # from the launch point
        assert last[1:4] == pytest.approx((*LAUNCH_300_M_SOUTH, 20.0))  # and back to it
        assert {k[3] for k in traj.knots} == {20.0}  # transits at the patrol height
        m = d.metrics
        # The region's nearest edge is 300 m away: the transits are at least that long.
        assert m.entry_length_m >= 300.0 - 1e-6 and m.return_length_m >= 300.0 - 1e-6
        assert m.path_length_m == pytest.approx(traj.length_m(), abs=1e-2)
        # Timed: the window is when the drone is on its coverage path; each transit takes at
        # least its length at cruise speed, the whole trajectory the whole length.
        assert drone.patrol_window_s is not None
        t_in, t_out = drone.patrol_window_s
        assert t_in >= m.entry_length_m / speed
        assert traj.end_time_s - t_out >= m.return_length_m / speed
        assert traj.duration_s >= m.path_length_m / speed
        lane_start = d.coverage.waypoints[d.coverage.entry_vertices - 1]
        assert traj.sample(t_in)[0][:2] == pytest.approx(lane_start, abs=1e-3)
        assert traj.sample(t_out)[0][:2] == pytest.approx(d.coverage.waypoints[-1], abs=1e-3)
        assert d.region.contains(Point(lane_start))
        # The transit out is outside the region until it reaches it; speed bounded throughout.
        step, rate = max_step_speed(traj, 0.1)
        assert rate <= speed * 1.001 and step <= speed * 1.001
        assert d.path[0] == pytest.approx(LAUNCH_300_M_SOUTH)
        assert d.path[-1] == pytest.approx(LAUNCH_300_M_SOUTH)
        assert len(d.transit_legs) == 2


def test_coverage_of_the_regions_is_unchanged_by_launch_points() -> None:
    without = _plan(None)
    with_launch = _plan([LAUNCH_300_M_SOUTH] * 3)
    regions = sorted(d.region.bounds for d in without.drones)
    assert sorted(d.region.bounds for d in with_launch.drones) == regions
    params = with_launch.plan.parameters
    for d in with_launch.drones:
        drone = with_launch.plan.drones[d.sysid]
        assert drone.patrol_window_s is not None
        # Sampled only over the patrol window: the transits add nothing to the coverage.
        t_in, t_out = drone.patrol_window_s
        patrol = [k for k in drone.trajectory.knots if t_in <= k[0] <= t_out]
        seen = sampled_footprint(
            type(drone.trajectory)(knots=patrol), params.swath_m, params.swath_m, 1.0
        )
        assert d.region.intersection(seen).area / d.region.area >= 0.995
        assert d.metrics.covered_fraction >= 0.995
        assert d.metrics.path_ratio == pytest.approx(without.drones[0].metrics.path_ratio, rel=0.05)
    # Without launch points there are no transits and the patrol is the whole trajectory.
    for d in without.drones:
        drone = without.plan.drones[d.sysid]
        assert d.metrics.return_length_m == 0.0 and d.transit_legs == []
        assert drone.patrol_window_s == (0.0, drone.trajectory.end_time_s)


@pytest.mark.parametrize(
    "no_fly",
    [[], [box(250.0, -220.0, 350.0, -150.0)]],  # nothing / a no-fly zone across the way
    ids=["clear", "no-fly-in-the-way"],
)
def test_keep_in_holds_every_trajectory_point_with_margin_and_the_launch_points(
    no_fly: list[Polygon],
) -> None:
    launches = [(300.0, -300.0), (-250.0, 50.0), (900.0, 400.0)]
    result = _plan(launches, no_fly)
    assert result.keep_in is not None
    stored = result.plan.keep_in
    assert stored is not None and stored.holes == []
    keep_in = stored.as_shapely()
    assert keep_in.is_valid and keep_in.covers(AREA.buffer(19.0))
    for launch in launches:
        assert result.plan.in_keep_in(*launch)
        assert result.plan.keep_in_clearance_m(*launch) >= 19.0
    for d in result.drones:
        traj = result.plan.drones[d.sysid].trajectory
        assert in_interior_length(path_line(traj), no_fly) == 0.0  # transits go round it
        clearances = [
            result.plan.keep_in_clearance_m(*traj.sample(t)[0][:2]) for t in _times(traj.knots)
        ]
        assert min(clearances) >= 19.0  # 20 m, less the round caps' polygon chords
    assert not result.plan.in_keep_in(300.0, -400.0)  # 100 m beyond the launch point
    assert result.plan.keep_in_clearance_m(300.0, -400.0) < -50.0


def test_keep_in_without_launch_points_is_the_area_widened() -> None:
    result = _plan(None)
    assert result.plan.keep_in is not None
    keep_in = result.plan.keep_in.as_shapely()
    assert keep_in.covers(AREA.buffer(19.0)) and AREA.buffer(20.5).covers(keep_in)


def test_launch_points_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(fc(FIELD)))  # 600 m x 300 m
    out = tmp_path / "plan"
    launch = _lat_lon(300.0, -300.0)  # 300 m south of the area
    argv = ["plan", "--area", str(area), "--drones", "3", "--out", str(out), "--quiet"]
    assert main([*argv, "--launch", launch, "--ground-alt-m", "950"]) == 0
    plan = load_plan(out / "plan.yaml")
    assert plan.keep_in is not None and plan.origin.alt_m == 950.0
    starts = {d.start_m for d in plan.drones.values()}
    assert len(starts) == 1  # one point for all
    (start,) = starts
    for drone in plan.drones.values():
        assert drone.metrics is not None and drone.metrics.entry_length_m >= 295.0
        assert plan.in_keep_in(*start)
        assert drone.trajectory.knots[-1][1:3] == pytest.approx(start, abs=1e-3)
    qgc = json.loads((out / "drone_1.plan").read_text())
    takeoff = qgc["mission"]["items"][0]
    assert takeoff["command"] == 22
    assert f"{takeoff['params'][4]:.5f},{takeoff['params'][5]:.5f}" == (
        f"{float(launch.split(',')[0]):.5f},{float(launch.split(',')[1]):.5f}"
    )
    assert qgc["mission"]["plannedHomePosition"][2] == pytest.approx(950.0, abs=0.1)
    capsys.readouterr()
    # One launch point per drone, in drone order.
    out2 = tmp_path / "plan2"
    per_drone = ";".join(_lat_lon(x, -300.0) for x in (0.0, 300.0, 600.0))
    argv2 = ["plan", "--area", str(area), "--sysids", "4,5,6", "--out", str(out2), "--quiet"]
    assert main([*argv2, "--launch", per_drone, "--ground-alt-m", "10"]) == 0
    plan2 = load_plan(out2 / "plan.yaml")
    xs = [plan2.drones[s].start_m[0] for s in (4, 5, 6)]
    assert xs == sorted(xs) and xs[1] - xs[0] == pytest.approx(300.0, abs=1.0)


@pytest.mark.parametrize(
    ("launch", "drones", "message", "where"),
    [
        (f"{_lat_lon(0, -50)};{_lat_lon(100, -50)}", "3", "--launch has 2 points for 3 drones", ""),
        ("42.63", "3", "bad launch point: expected LAT,LON, got '42.63'", "--launch point 1"),
        (f"{_lat_lon(0, -50)};42.6,east", "3", "expected numbers LAT,LON", "--launch point 2"),
        ("91.0,13.29", "3", "latitude 91.0 is outside", "--launch point 1"),
        (f"{_lat_lon(0, -50)},900", "3", "expected LAT,LON", "--launch point 1"),
        (";", "3", "--launch holds no point", ""),
        (_lat_lon(300, -5300), "3", "is 5.3 km from the area, more than 5 km", ""),
        (_lat_lon(300, -60_000), "3", "km from the area, more than 5 km", ""),
        (
            _lat_lon(150, 150),
            "3",
            "launch point 1 (drone 1) is inside a no-fly zone",
            "features[1]",
        ),
    ],
)
def test_bad_launch_inputs_are_one_line_errors_and_write_nothing(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    launch: str,
    drones: str,
    message: str,
    where: str,
) -> None:
    area = fc(FIELD, polygon(rect_m(100, 100, 200, 200), no_fly=True))
    err = run_bad_cli(tmp_path, capsys, area, "--launch", launch, drones=drones)
    assert message in err
    assert where in err


def test_launch_and_starts_together_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = _lat_lon(0, -50)
    err = run_bad_cli(tmp_path, capsys, fc(FIELD), "--launch", p, "--starts", p)
    assert "give --launch or --starts" in err


def test_a_no_fly_zone_walling_the_launch_point_off_is_refused() -> None:
    ring = box(200.0, -400.0, 400.0, -200.0).difference(box(220.0, -380.0, 380.0, -220.0))
    with pytest.raises(PlanError, match="wall some launch points off"):
        _plan([LAUNCH_300_M_SOUTH] * 3, [Polygon(ring.exterior, [ring.interiors[0]])])


def test_transits_avoid_a_no_fly_zone_across_the_straight_line() -> None:
    zone = box(200.0, -250.0, 400.0, -150.0)
    result = _plan([LAUNCH_300_M_SOUTH] * 3, [zone])
    for d in result.drones:
        for leg in d.transit_legs:
            line = LineString(leg)
            assert line.intersection(zone.buffer(-0.01)).length == 0.0
            assert len(leg) >= 3  # went round a corner of the zone
        assert not math.isclose(d.metrics.entry_length_m, 0.0)
