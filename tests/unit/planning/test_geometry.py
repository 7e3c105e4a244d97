"""The planner's building blocks: camera footprint, partition, routing, timing."""

from __future__ import annotations

import math

import pytest
from shapely.geometry import LineString, Polygon, box

from groundstation.planning.camera import footprint
from groundstation.planning.partition import compactness, partition
from groundstation.planning.routing import Router
from groundstation.planning.timing import knots_for_path, simplify
from swarmcore.errors import PlanError
from swarmcore.plan import Trajectory


def test_nadir_footprint_is_the_papers_40_m_square() -> None:
    fp = footprint(20.0, 90.0, -90.0)
    assert (fp.swath_m, fp.back_m, fp.front_m) == pytest.approx((40.0, 20.0, 20.0))
    assert fp.end_reach_m == pytest.approx(20.0)


def test_tilted_footprint_matches_the_ray_angles() -> None:
    # Pitched 60 deg below the horizon (30 deg from nadir) with a 60 deg FOV: the near edge
    # ray is vertical, the far edge ray 60 deg from nadir.
    fp = footprint(20.0, 60.0, -60.0)
    assert fp.back_m == pytest.approx(0.0, abs=1e-9)
    assert fp.front_m == pytest.approx(20.0 * math.tan(math.radians(60.0)))
    # Near-edge corner: the pixel ray (right, down, forward) = (tan 30, tan 30, 1) of a camera
    # whose optical axis is pitched 60 deg below the horizon, intersected with the ground.
    t = math.tan(math.radians(30.0))
    pitch = math.radians(60.0)
    axis = (math.cos(pitch), 0.0, -math.sin(pitch))  # (forward, left, up)
    down = (-math.sin(pitch), 0.0, -math.cos(pitch))  # image "down" = towards the drone
    right = (0.0, -1.0, 0.0)
    ray = [axis[i] + t * down[i] + t * right[i] for i in range(3)]
    scale = 20.0 / -ray[2]
    assert fp.back_m == pytest.approx(-ray[0] * scale, abs=1e-9)
    assert fp.swath_m == pytest.approx(2.0 * abs(ray[1]) * scale)
    with pytest.raises(PlanError, match="horizon"):
        footprint(20.0, 90.0, -30.0)


def test_partition_of_a_u_shape_needs_another_cut_direction() -> None:
    u = Polygon(
        [(0, 0), (300, 0), (300, 300), (200, 300), (200, 100), (100, 100), (100, 300), (0, 300)]
    )
    regions = partition(u, 2)
    assert all(isinstance(r, Polygon) for r in regions)  # connected
    assert [r.area for r in regions] == pytest.approx([u.area / 2] * 2, rel=1e-9)
    assert min(compactness(r) for r in regions) > 0.2


def test_partition_counts_and_balance() -> None:
    regions = partition(box(0, 0, 1000, 700), 7)
    assert len(regions) == 7
    assert max(r.area for r in regions) / min(r.area for r in regions) - 1 < 1e-6
    with pytest.raises(PlanError):
        partition(box(0, 0, 1, 1), 0)


def test_routes_stay_inside_around_a_hole() -> None:
    poly = box(0, 0, 100, 100).difference(box(40, 20, 60, 80))
    router = Router(poly)
    path = router.path((50.0, 10.0), (50.0, 90.0))
    assert path[0] == (50.0, 10.0) and path[-1] == (50.0, 90.0)
    assert len(path) == 4  # round two corners of the hole
    line = LineString(path)
    assert poly.buffer(1e-6).covers(line)
    # (50,10) -> (40,20) -> (40,80) -> (50,90) (or the mirror image)
    assert line.length == pytest.approx(2 * math.hypot(10, 10) + 60, rel=1e-9)
    assert router.path((10.0, 10.0), (90.0, 10.0)) == [(10.0, 10.0), (90.0, 10.0)]


def test_timing_profile_respects_speed_accel_and_stops_at_corners() -> None:
    pts = [(0.0, 0.0), (100.0, 0.0), (100.0, 4.0), (0.0, 4.0), (0.0, 4.0)]
    knots, turns = knots_for_path(pts, 20.0, 5.0, 1.0, math.radians(30.0))
    assert turns == 2
    traj = Trajectory(knots=knots)
    dt = 0.01
    prev_v = None
    for i in range(int(traj.end_time_s / dt)):
        _, (vx, vy, vz, _) = traj.sample(i * dt + dt / 2)
        v = math.hypot(vx, vy)
        assert v <= 5.0 + 1e-9 and vz == 0.0
        if prev_v is not None:
            assert abs(v - prev_v) / dt <= 1.0 + 1e-6
        prev_v = v
    # A 4 m leg is too short for 5 m/s: triangle profile peaking at sqrt(a L) = 2 m/s.
    assert max(k[5] for k in knots if 1.0 < k[2] < 3.5) == pytest.approx(2.0)
    # Stopped at corners, turning on the spot.
    corner = [k for k in knots if (k[1], k[2]) == (100.0, 0.0)]
    assert [k[5] for k in corner] == [0.0, 0.0] and corner[1][4] == pytest.approx(
        math.pi / 2, abs=1e-6
    )


def test_simplify_drops_only_truly_collinear_points() -> None:
    assert simplify([(0, 0), (50, 0), (100, 0)]) == [(0, 0), (100, 0)]
    assert simplify([(0, 0), (50, 0.01), (100, 0)]) == [(0, 0), (50, 0.01), (100, 0)]
    assert simplify([(0, 0), (100, 0), (50, 0)]) == [(0, 0), (100, 0), (50, 0)]  # reversal kept
