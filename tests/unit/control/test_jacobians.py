"""Every task's Jacobian against central finite differences of its own value sigma(p)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.control.fence import PolygonArea
from companion.control.tasks.base import Task
from companion.control.tasks.camera import CameraYawTask, bearing_rad, bearing_rate_rad_s
from companion.control.tasks.collision import CollisionTask, YieldTask
from companion.control.tasks.geofence import BoundaryTask
from companion.control.tasks.navigation import PositionTask, YawTask
from companion.control.tasks.ring import RingShapeTask, RingSpacingTask
from companion.control.types import Target, Vec4

STEP = 1e-6
coord = st.floats(-80.0, 80.0)
yaw = st.floats(-3.0, 3.0)
poses = st.tuples(coord, coord, st.floats(0.0, 60.0), yaw)

TARGET = Target(3.0, -4.0, 0.0, 0.5, -0.2)
# a non-convex L-shaped keep-in area and a no-fly square
L_SHAPE = PolygonArea(
    ((0.0, 0.0), (60.0, 0.0), (60.0, 25.0), (25.0, 25.0), (25.0, 60.0), (0.0, 60.0))
)
NO_FLY = PolygonArea(((30.0, 30.0), (40.0, 30.0), (40.0, 40.0), (30.0, 40.0)))


def numeric_jacobian(task: Task, p: Vec4) -> np.ndarray:
    rows = []
    for k in range(4):
        hi = list(p)
        lo = list(p)
        hi[k] += STEP
        lo[k] -= STEP
        diff = np.subtract(
            task.value((hi[0], hi[1], hi[2], hi[3])), task.value((lo[0], lo[1], lo[2], lo[3]))
        )
        diff = (
            np.vectorize(math.remainder)(diff, 2.0 * math.pi)
            if task.name in ("yaw", "camera", "ring_spacing")
            else diff
        )
        rows.append(diff / (2.0 * STEP))
    return np.array(rows).T


def assert_jacobian(task: Task, p: Vec4) -> None:
    analytic = np.array(task.jacobian(p), dtype=float)
    assert analytic.shape == (task.dim, 4)
    numeric = numeric_jacobian(task, p)
    np.testing.assert_allclose(analytic, numeric, atol=1e-5, rtol=1e-5)
    term = task.term(p)
    np.testing.assert_allclose(np.array(term.jacobian, dtype=float), analytic, atol=1e-12)
    assert len(term.rate) == task.dim and len(term.error) == task.dim
    if term.orthonormal:  # the composer's fast path trusts this claim: check it
        np.testing.assert_allclose(analytic @ analytic.T, np.eye(task.dim), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(poses)
def test_position_and_yaw(p: Vec4) -> None:
    assert_jacobian(PositionTask((1.0, 2.0, 3.0), (0.5, 0.0, 0.0)), p)
    assert_jacobian(YawTask(0.7, 0.1), p)
    assert_jacobian(CameraYawTask(TARGET, 1.0, -2.0), p)


@settings(max_examples=100, deadline=None)
@given(poses, st.tuples(coord, coord, st.floats(0.0, 60.0)))
def test_collision(p: Vec4, other: tuple[float, float, float]) -> None:
    if math.dist(p[:3], other) < 1e-2:
        return
    task = CollisionTask(1, 2, other, (1.0, 0.0, 0.0))
    assert_jacobian(task, p)
    # the Jacobian of the distance is the unit vector r, pointing away from the neighbour
    row = task.jacobian(p)[0]
    assert math.isclose(math.hypot(*row), 1.0, rel_tol=1e-12)
    assert row[3] == 0.0
    sideways = YieldTask.from_collisions([task], p, 1.5)
    if sideways is not None:
        assert_jacobian(sideways, p)


@settings(max_examples=100, deadline=None)
@given(poses)
def test_ring(p: Vec4) -> None:
    if math.hypot(p[0] - TARGET.x_m, p[1] - TARGET.y_m) < 0.1:
        return
    assert_jacobian(RingShapeTask(TARGET, 10.0, 20.0), p)
    assert_jacobian(RingSpacingTask(TARGET, 1, [(2, 0.3), (3, 2.0)]), p)


@settings(max_examples=150, deadline=None)
@given(st.tuples(st.floats(-20.0, 80.0), st.floats(-20.0, 80.0), st.floats(0.0, 60.0), yaw))
def test_fence(p: Vec4) -> None:
    for kind, area in (("keep_in", L_SHAPE), ("no_fly", NO_FLY)):
        for edge in (0, 1):
            task = BoundaryTask(kind, 5.0, area=area, edge=edge)
            # finite differences are meaningless where the nearest edge switches (the medial axis)
            rows = area.nearest_edges(p[0], p[1], 3)
            gaps = [abs(abs(rows[i][0]) - abs(rows[i + 1][0])) for i in range(2)]
            if min(gaps) < 1e-3 or abs(rows[0][0]) < 1e-3:
                continue
            allowed = rows[0][0] > 0.0 if kind == "keep_in" else rows[0][0] < 0.0
            if edge == 1 and not allowed:  # the second edge is used only on the allowed side
                continue
            assert_jacobian(task, p)
    assert_jacobian(BoundaryTask("floor", 2.0, level_m=5.0), p)
    assert_jacobian(BoundaryTask("ceiling", 2.0, level_m=50.0), p)


@pytest.mark.parametrize("velocity", [(1.0, 0.0), (0.0, -3.0), (2.0, 2.0)])
def test_camera_feed_forward_is_the_bearing_rate(velocity: tuple[float, float]) -> None:
    """The camera's desired rate carries d(bearing)/dt along the motion: check it numerically."""
    x, y = 20.0, 15.0
    dt = 1e-6
    vx, vy = velocity

    def bearing_at(t: float) -> float:
        moved = Target(TARGET.x_m + TARGET.vx_m_s * t, TARGET.y_m + TARGET.vy_m_s * t)
        return bearing_rad(x + vx * t, y + vy * t, moved)

    numeric = math.remainder(bearing_at(dt) - bearing_at(-dt), 2 * math.pi) / (2 * dt)
    assert math.isclose(bearing_rate_rad_s(x, y, vx, vy, TARGET), numeric, rel_tol=1e-6)
