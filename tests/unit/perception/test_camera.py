"""The camera model: the in-view test, the footprint, aiming, and the confirmation speed bound."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point

from companion.perception import (
    CameraModel,
    CameraPointing,
    footprint,
    footprint_length_m,
    ground_point_of_ray,
    in_view,
    max_confirmation_speed_m_s,
    pointing_along_travel,
    pointing_at,
    teammates_in_view,
)

NADIR = CameraPointing(0.0, -math.pi / 2.0)
CAM = CameraModel()  # 90 deg square, nadir gimbal, 80 m range


def test_nadir_90_degree_camera_at_20_m_sees_a_40_m_square() -> None:
    area = footprint(CAM, (0.0, 0.0, 20.0), NADIR)
    min_x, min_y, max_x, max_y = area.bounds
    assert (min_x, min_y, max_x, max_y) == pytest.approx((-20.0, -20.0, 20.0, 20.0), abs=1e-9)
    assert area.area == pytest.approx(1600.0)
    assert in_view(CAM, (0.0, 0.0, 20.0), NADIR, (19.9, -19.9, 0.0))
    assert not in_view(CAM, (0.0, 0.0, 20.0), NADIR, (20.1, 0.0, 0.0))
    assert footprint_length_m(area, 0.0) == pytest.approx(40.0)


def test_range_limits_what_is_seen() -> None:
    short = CameraModel(range_m=25.0)  # sqrt(25^2 - 20^2) = 15 m of ground reach
    assert in_view(short, (0.0, 0.0, 20.0), NADIR, (14.9, 0.0, 0.0))
    assert not in_view(short, (0.0, 0.0, 20.0), NADIR, (15.1, 0.0, 0.0))
    area = footprint(short, (0.0, 0.0, 20.0), NADIR)
    assert area.bounds[2] == pytest.approx(15.0, abs=0.05)
    assert footprint(short, (0.0, 0.0, 30.0), NADIR).is_empty  # higher than its range


def test_points_behind_or_above_a_forward_camera_are_not_seen() -> None:
    forward = CameraPointing(0.0, math.radians(-30.0))
    assert in_view(CAM, (0.0, 0.0, 20.0), forward, (34.6, 0.0, 0.0))  # on the axis
    assert not in_view(CAM, (0.0, 0.0, 20.0), forward, (-10.0, 0.0, 0.0))  # behind
    assert not in_view(CAM, (0.0, 0.0, 20.0), forward, (30.0, 0.0, 40.0))  # above the frustum


@settings(max_examples=300, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    pitch=st.floats(-math.pi / 2.0, math.radians(-10.0)),
    height=st.floats(5.0, 60.0),
    x=st.floats(-90.0, 90.0),
    y=st.floats(-90.0, 90.0),
)
def test_footprint_is_exactly_the_ground_in_view(
    yaw: float, pitch: float, height: float, x: float, y: float
) -> None:
    position = (3.0, -4.0, height)
    pointing = CameraPointing(yaw, pitch)
    area = footprint(CAM, position, pointing)
    point = Point(x, y)
    # away from the boundary (the range disc is a 64-gon), both tests must agree
    assume(area.is_empty or area.exterior.distance(point) > 0.5)
    seen = in_view(CAM, position, pointing, (x, y, 0.0))
    if seen:
        # the inscribed 64-gon may miss a sliver just inside the true circle
        reach = math.sqrt(CAM.range_m**2 - height**2)
        assume(math.hypot(x - 3.0, y + 4.0) < reach * math.cos(math.pi / 64.0) - 0.5)
    assert seen == (not area.is_empty and area.contains(point))


def test_aiming_along_travel_and_at_the_target() -> None:
    camera = CameraModel.from_degrees(90.0, gimbal_pitch_deg=-60.0)
    travel = pointing_along_travel(camera, yaw_rad=0.0, vx_m_s=0.0, vy_m_s=5.0)
    assert travel.yaw_rad == pytest.approx(math.pi / 2.0)
    assert travel.pitch_rad == pytest.approx(math.radians(-60.0))
    hovering = pointing_along_travel(camera, yaw_rad=1.0, vx_m_s=0.1, vy_m_s=0.0)
    assert hovering.yaw_rad == 1.0  # nearly still: keeps its yaw

    position, target = (10.0, 10.0, 20.0), (0.0, 0.0, 0.0)
    aim = pointing_at(position, target)
    assert aim.yaw_rad == pytest.approx(math.radians(-135.0))
    assert aim.pitch_rad == pytest.approx(-math.atan2(20.0, math.hypot(10.0, 10.0)))
    assert in_view(camera, position, aim, target)
    # the ray through the image centre lands on the target
    centre = ground_point_of_ray(position, aim, camera, 0.0, 0.0)
    assert centre == pytest.approx(target, abs=1e-9)


def test_image_corners_project_onto_footprint_corners() -> None:
    area = footprint(CAM, (0.0, 0.0, 20.0), CameraPointing(0.0, -math.pi / 2.0))
    corner = ground_point_of_ray((0.0, 0.0, 20.0), NADIR, CAM, 1.0, 1.0)
    assert corner is not None
    # nadir, yaw 0: image up is east, image right is south
    assert corner == pytest.approx((20.0, -20.0, 0.0))
    assert area.exterior.distance(Point(corner[0], corner[1])) < 1e-6
    assert ground_point_of_ray((0.0, 0.0, 20.0), CameraPointing(0.0, 0.2), CAM, 0.0, 0.0) is None


def test_confirmation_speed_bound() -> None:
    # 40 m footprint, 10 frames/s, 5 frames: 80 m/s (the paper's bound); 4 m/s for 100 frames
    assert max_confirmation_speed_m_s(40.0, 10.0, 5) == pytest.approx(80.0)
    assert max_confirmation_speed_m_s(40.0, 1.0, 10) == pytest.approx(4.0)
    with pytest.raises(ValueError):
        max_confirmation_speed_m_s(40.0, 10.0, 0)


def test_ring_inside_altitude_cot_half_fov_keeps_teammates_out_of_view() -> None:
    """The definition of "non-overlapping fields of view" (docs/mission.md): no teammate inside
    another's frustum, every camera aimed at the target. At one altitude h that holds for any
    spacing when the ring radius is at most h cot(fov_v / 2) (teammates are above the top of the
    frustum), and fails on a wider ring."""
    target = (26.4, 72.3, 0.0)

    def ring(radius_m: float, bearings_deg: list[float]) -> list[tuple[int, tuple[float, ...]]]:
        return [
            (
                i + 1,
                (
                    target[0] + radius_m * math.cos(math.radians(b)),
                    target[1] + radius_m * math.sin(math.radians(b)),
                    20.0,
                ),
            )
            for i, b in enumerate(bearings_deg)
        ]

    for bearings in ([0.0, 120.0, 240.0], [0.0, 170.0, 190.0], [0.0, 90.0, 180.0, 270.0]):
        members = ring(15.0, bearings)
        assert teammates_in_view(CAM, members, target) == []  # type: ignore[arg-type]
        for _, p in members:
            assert in_view(CAM, p, pointing_at(p, target), target)  # type: ignore[arg-type]
    wide = teammates_in_view(CAM, ring(30.0, [0.0, 120.0, 240.0]), target)  # type: ignore[arg-type]
    assert (1, 2) in wide and (1, 3) in wide


def test_bad_camera_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        CameraModel(fov_h_rad=math.pi)
    with pytest.raises(ValueError):
        CameraModel(gimbal_pitch_rad=0.5)
    with pytest.raises(ValueError):
        CameraModel(range_m=0.0)
