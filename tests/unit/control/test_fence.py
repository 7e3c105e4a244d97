"""The geofence geometry against shapely, and its validation."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from companion.control.errors import ControlConfigError
from companion.control.fence import Geofence, PolygonArea

L_VERTICES = ((0.0, 0.0), (60.0, 0.0), (60.0, 25.0), (25.0, 25.0), (25.0, 60.0), (0.0, 60.0))
L_SHAPE = PolygonArea(L_VERTICES)
L_SHAPELY = Polygon(L_VERTICES)


@settings(max_examples=300, deadline=None)
@given(st.floats(-30.0, 90.0), st.floats(-30.0, 90.0))
def test_signed_distance_matches_shapely(x: float, y: float) -> None:
    d, gx, gy = L_SHAPE.signed_distance_m(x, y)
    expected = L_SHAPELY.exterior.distance(Point(x, y))
    assert abs(d) == pytest.approx(expected, abs=1e-9)
    if expected > 1e-9:
        assert (d > 0) == L_SHAPELY.contains(Point(x, y))
    assert math.hypot(gx, gy) == pytest.approx(1.0)
    # stepping along the gradient moves into the polygon: d grows (away from the medial axis)
    if abs(d) > 1e-3:
        step = min(1e-3, 0.5 * abs(d))
        assert L_SHAPE.signed_distance_m(x + step * gx, y + step * gy)[0] >= d - 1e-9


def test_clockwise_input_is_reoriented_and_closed_rings_accepted() -> None:
    area = PolygonArea(((0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0), (0.0, 0.0)))
    assert Polygon(area.vertices).exterior.is_ccw
    assert len(area.vertices) == 4
    assert area.signed_distance_m(5.0, 2.0) == pytest.approx((2.0, 0.0, 1.0))
    assert area.signed_distance_m(-3.0, 5.0)[0] == pytest.approx(-3.0)
    # on the boundary: the inward normal
    assert area.signed_distance_m(0.0, 5.0) == pytest.approx((0.0, 1.0, 0.0))


@pytest.mark.parametrize(
    "vertices",
    [
        ((0.0, 0.0), (1.0, 1.0)),
        ((0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0)),  # bow tie
        ((0.0, 0.0), (1.0, 0.0), (math.nan, 1.0)),
    ],
)
def test_bad_polygons_are_refused(vertices: tuple[tuple[float, float], ...]) -> None:
    with pytest.raises(ControlConfigError):
        PolygonArea(vertices)


def test_geofence_contains_and_band() -> None:
    fence = Geofence.build(
        keep_in=L_VERTICES,
        z_min_m=5.0,
        z_max_m=50.0,
        no_fly=[((5.0, 5.0), (10.0, 5.0), (10.0, 10.0), (5.0, 10.0))],
    )
    assert fence.contains(2.0, 2.0, 20.0)
    assert not fence.contains(7.0, 7.0, 20.0)  # no-fly
    assert not fence.contains(40.0, 40.0, 20.0)  # outside the L
    assert not fence.contains(2.0, 2.0, 60.0)
    assert not fence.contains(2.0, 2.0, 1.0)
    with pytest.raises(ControlConfigError):
        Geofence(z_min_m=10.0, z_max_m=5.0)
