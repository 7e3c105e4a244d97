"""Ring geometry: the default radius and the "non-overlapping fields of view" check."""

from __future__ import annotations

import math

import pytest

from companion.control import CameraView, Target, default_ring_radius_m, ring_views_clear
from companion.control.tasks.camera import gimbal_pitch_rad
from companion.control.tasks.ring import ring_gaps_rad

TARGET = Target(26.4166, 72.2725, 0.0)


def ring(n: int, radius_m: float, height_m: float, phase_rad: float = 0.3) -> list[CameraView]:
    views = []
    for k in range(n):
        a = phase_rad + 2 * math.pi * k / n
        x, y = TARGET.x_m + radius_m * math.cos(a), TARGET.y_m + radius_m * math.sin(a)
        views.append(
            CameraView(x, y, height_m, a + math.pi, gimbal_pitch_rad(x, y, height_m, TARGET))
        )
    return views


@pytest.mark.parametrize("n", range(2, 13))
def test_default_radius_keeps_the_chord_above_sigma_ca_with_margin(n: int) -> None:
    r = default_ring_radius_m(n, sigma_ca_m=10.0)
    assert 2 * r * math.sin(math.pi / n) >= 1.5 * 10.0 - 1e-9
    assert r >= 10.0


def test_paper_case_radius() -> None:
    assert default_ring_radius_m(3) == 10.0  # 8.66 m from the chord, raised to the minimum
    assert default_ring_radius_m(6) == pytest.approx(15.0)


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_a_perfect_ring_has_clear_views(n: int) -> None:
    report = ring_views_clear(ring(n, default_ring_radius_m(n), 20.0), TARGET)
    assert report.ok, report
    assert report.spacing_error_rad < 1e-9 and report.aim_error_rad < 1e-9


def test_uneven_spacing_is_reported() -> None:
    views = ring(3, 10.0, 20.0)
    moved = views[1]
    a = math.atan2(moved.y_m - TARGET.y_m, moved.x_m - TARGET.x_m) + math.radians(8.0)
    x, y = TARGET.x_m + 10 * math.cos(a), TARGET.y_m + 10 * math.sin(a)
    views[1] = CameraView(x, y, 20.0, a + math.pi, gimbal_pitch_rad(x, y, 20.0, TARGET))
    report = ring_views_clear(views, TARGET)
    assert not report.ok
    assert report.spacing_error_rad == pytest.approx(math.radians(8.0))


def test_a_camera_not_on_the_target_is_reported() -> None:
    views = ring(3, 10.0, 20.0)
    v = views[0]
    views[0] = CameraView(v.x_m, v.y_m, v.z_m, v.yaw_rad + math.radians(20.0), v.pitch_rad)
    report = ring_views_clear(views, TARGET)
    assert not report.ok and report.aim_error_rad > math.radians(5.0)  # 20 deg of yaw at -63 deg


def test_a_ring_wider_than_the_height_puts_teammates_in_view() -> None:
    """R < h cot(fov/2) is the condition; at R = 2 h an opposite teammate is in the frustum."""
    report = ring_views_clear(ring(4, 40.0, 20.0), TARGET)
    assert not report.ok
    assert (0, 2) in report.intrusions
    assert ring_views_clear(ring(4, 19.0, 20.0), TARGET).ok


def test_gaps_order_by_bearing_and_split_ties_by_id() -> None:
    ahead, behind = ring_gaps_rad(1, 0.0, [(2, 1.0), (3, -2.0)])
    assert ahead == pytest.approx(1.0) and behind == pytest.approx(2.0)
    # two drones on the same bearing: each sees the other on a different side
    a1, _ = ring_gaps_rad(1, 0.5, [(2, 0.5)])
    _, b2 = ring_gaps_rad(2, 0.5, [(1, 0.5)])
    assert a1 < 1e-6 and b2 < 1e-6
    assert ring_gaps_rad(1, 0.0, []) == (2 * math.pi, 2 * math.pi)
