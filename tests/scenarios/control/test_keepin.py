"""Closed loop: the drone never leaves its keep-in polygon or altitude band, never enters a no-fly
polygon, whatever the reference or the neighbours ask."""

from __future__ import annotations

import numpy as np

from companion.control import Geofence, Objective, Reference

from .sim import Body, History, simulate

SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0))
NO_FLY = ((40.0, 40.0), (60.0, 40.0), (60.0, 60.0), (40.0, 60.0))
FENCE = Geofence.build(keep_in=SQUARE, z_min_m=5.0, z_max_m=60.0, no_fly=[NO_FLY])
TAU_S = 0.3


def assert_always_allowed(h: History, fence: Geofence = FENCE) -> None:
    for pose in h.poses:
        for x, y, z, _ in pose:
            assert fence.contains(x, y, z), (x, y, z)


def test_a_reference_running_out_of_the_polygon() -> None:
    ref = lambda t, b: Objective.track(Reference(50.0 + 6.0 * t, 20.0, 20.0, 6.0, 0.0, 0.0))  # noqa: E731
    h = simulate([Body(1, 50.0, 20.0, 20.0)], ref, 30.0, tau_s=TAU_S, fence=FENCE)
    assert_always_allowed(h)
    last = h.pose_array()[-1, 0]
    assert 95.0 < last[0] < 100.0  # it went as far as the fence lets it, inside the margin


def test_goto_through_a_corner_and_below_the_floor() -> None:
    goal = lambda t, b: Objective.goto(150.0, 150.0, 1.0, cruise_speed_m_s=8.0)  # noqa: E731
    h = simulate([Body(1, 80.0, 70.0, 20.0)], goal, 40.0, tau_s=TAU_S, fence=FENCE)
    assert_always_allowed(h)
    last = h.pose_array()[-1, 0]
    assert last[0] > 95.0 and last[1] > 95.0 and 5.0 <= last[2] < 7.0


def test_the_no_fly_zone_is_not_entered() -> None:
    goal = lambda t, b: Objective.goto(50.0, 90.0, 20.0, cruise_speed_m_s=5.0)  # noqa: E731
    h = simulate([Body(1, 50.0, 10.0, 20.0)], goal, 30.0, tau_s=TAU_S, fence=FENCE)
    assert_always_allowed(h)


def test_a_neighbour_pushing_towards_the_fence() -> None:
    """Drone 2 holds 3 m from the east edge; drone 1 flies at it from the west: collision
    avoidance pushes 2 towards the edge, and the fence above it keeps 2 inside."""
    goals = {1: (99.0, 20.0, 20.0), 2: (97.0, 20.0, 20.0)}
    bodies = [Body(1, 60.0, 20.0, 20.0), Body(2, 97.0, 20.0, 20.0)]
    h = simulate(
        bodies, lambda t, b: Objective.goto(*goals[b.drone_id]), 30.0, tau_s=TAU_S, fence=FENCE
    )
    assert_always_allowed(h)
    assert any(tick[1].diagnostics.collision_ids == (1,) for tick in h.outputs)
    assert np.isfinite(np.array(h.commands)).all()


def test_drone_starting_outside_comes_back_in() -> None:
    h = simulate(
        [Body(1, 104.0, 50.0, 20.0)],
        lambda t, b: Objective.hold(104.0, 50.0, 20.0),
        20.0,
        tau_s=TAU_S,
        fence=FENCE,
    )
    last = h.pose_array()[-1, 0]
    assert FENCE.contains(*last[:3]) and last[0] < 100.0
    # and on the way in it never moved further out
    xs = h.pose_array()[:, 0, 0]
    assert xs.max() <= 104.0 + 1e-9
