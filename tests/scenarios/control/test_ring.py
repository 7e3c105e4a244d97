"""Closed loop: n drones converge onto the ring around a target (the paper's Phase 3).

Acceptance: within 60 s of simulated time the bearing gaps are 2 pi / n within 5 deg and every
range within 0.5 m of the ring radius; no crossings (the drones' cyclic order by bearing never
changes during the run); the separation bound holds; and the views are "non-overlapping"
(formation.ring_views_clear: spacing, cameras on the target, no teammate in a view frustum).
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from companion.control import (
    CameraView,
    ControllerParams,
    Objective,
    RingSpec,
    Target,
    default_ring_radius_m,
    orbit_reference,
    pair_separation_bound_m,
    ring_views_clear,
)

from .sim import Body, History, simulate

TARGET = Target(26.4166, 72.2725, 0.0)  # the paper's run
ALT_M = 20.0
TAU_S, DT_S, DELAY = 0.3, 0.05, 1


def random_starts(n: int, seed: int) -> list[Body]:
    rng = random.Random(seed)
    bodies: list[Body] = []
    while len(bodies) < n:
        a, d = rng.uniform(0.0, 2 * math.pi), rng.uniform(30.0, 120.0)
        b = Body(
            len(bodies) + 1,
            TARGET.x_m + d * math.cos(a),
            TARGET.y_m + d * math.sin(a),
            ALT_M + rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
        )
        if all(math.dist((b.x_m, b.y_m), (o.x_m, o.y_m)) > 15.0 for o in bodies):
            bodies.append(b)
    return bodies


def cyclic_order(theta: np.ndarray) -> tuple[int, ...]:
    order = [int(i) for i in np.argsort(theta)]
    k = order.index(0)
    return tuple(order[k:] + order[:k])


def check_ring(h: History, n: int, radius_m: float, ring_from_s: float = 0.0) -> None:
    poses = h.pose_array()
    theta = np.arctan2(poses[:, :, 1] - TARGET.y_m, poses[:, :, 0] - TARGET.x_m)
    on_ring = [k for k, t in enumerate(h.t_s) if t >= ring_from_s]
    orders = {cyclic_order(theta[k]) for k in on_ring}
    assert len(orders) == 1, "the drones changed order by bearing (a crossing)"
    last = poses[-1]
    rho = np.hypot(last[:, 0] - TARGET.x_m, last[:, 1] - TARGET.y_m)
    assert np.abs(rho - radius_m).max() < 0.5
    assert np.abs(last[:, 2] - ALT_M).max() < 0.5
    views = [
        CameraView(p[0], p[1], p[2], p[3], out.gimbal_pitch_rad)
        for p, out in zip(last, h.outputs[-1], strict=True)
    ]
    report = ring_views_clear(views, TARGET, spacing_tol_rad=math.radians(5.0))
    assert report.spacing_error_rad < math.radians(5.0)
    assert report.ok, report
    bound = pair_separation_bound_m(ControllerParams(), 5.0, TAU_S, DT_S, DELAY)
    assert h.min_pairwise_distance_m() >= bound


@pytest.mark.parametrize("n", [2, 3, 5, 8])
@pytest.mark.parametrize("seed", [0, 1])
def test_converge_onto_the_ring(n: int, seed: int) -> None:
    radius = default_ring_radius_m(n)
    ring = RingSpec(radius, ALT_M, member_ids=frozenset(range(1, n + 1)))
    h = simulate(
        random_starts(n, seed),
        lambda t, b: Objective.ring_around(TARGET, ring),
        60.0,
        DT_S,
        TAU_S,
        DELAY,
    )
    check_ring(h, n, radius)


def test_paper_case_detector_orbits_then_teammates_join() -> None:
    """UAV 1 orbits the target at 5 deg/s (Phase 2) for 20 s, then all three form the ring."""
    radius = default_ring_radius_m(3)
    ring = RingSpec(radius, ALT_M, member_ids=frozenset({1, 2, 3}))
    bodies = [
        Body(1, TARGET.x_m + 15.0, TARGET.y_m, ALT_M),
        Body(2, TARGET.x_m + 150.0, TARGET.y_m + 40.0, ALT_M),  # patrolling the next regions
        Body(3, TARGET.x_m - 120.0, TARGET.y_m - 60.0, ALT_M),
    ]

    def objective(t: float, b: Body) -> Objective:
        if b.drone_id == 1 and t < 20.0:
            ref = orbit_reference(TARGET.x_m, TARGET.y_m, ALT_M, 15.0, math.radians(5.0), t)
            return Objective.orbit(ref, TARGET)
        return Objective.ring_around(TARGET, ring)

    h = simulate(bodies, objective, 80.0, DT_S, TAU_S, DELAY)
    check_ring(h, 3, radius, ring_from_s=20.0)  # the orbit itself sweeps past the others' bearings


def test_a_rotating_ring_keeps_its_spacing() -> None:
    n, radius = 4, default_ring_radius_m(4)
    ring = RingSpec(radius, ALT_M, omega_rad_s=math.radians(5.0), member_ids=frozenset(range(1, 5)))
    h = simulate(
        random_starts(n, 3),
        lambda t, b: Objective.ring_around(TARGET, ring),
        60.0,
        DT_S,
        TAU_S,
        DELAY,
    )
    check_ring(h, n, radius)
    poses = h.pose_array()
    theta = np.unwrap(np.arctan2(poses[:, 0, 1] - TARGET.y_m, poses[:, 0, 0] - TARGET.x_m))
    rate = (theta[-1] - theta[-201]) / (200 * DT_S)
    assert rate == pytest.approx(math.radians(5.0), rel=0.02)
