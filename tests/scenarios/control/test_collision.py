"""Closed loop: 2, 3 and 10 drones sent through each other's paths.

Every pairwise distance must stay above `pair_separation_bound_m` (docs/controller.md): with
sigma_CA = 10 m, cruise 5 m/s, a 0.3 s velocity lag, 20 Hz control and neighbour data one tick
old, that is 4.5 m = 0.45 sigma_CA (2.1 m at the 8 m/s speed limit). The runs measure about
0.83 sigma_CA (5 m/s) and 0.75 sigma_CA (8 m/s). Every drone must also get to its goal: the
sideways yield task breaks the head-on deadlock that pure avoidance gets into.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import ControllerParams, Objective, Reference, pair_separation_bound_m

from .sim import Body, History, simulate

TAU_S, DT_S, DELAY = 0.3, 0.05, 1
PARAMS = ControllerParams()
Goals = dict[int, tuple[float, float, float]]


def swap(n: int, speed: float, duration: float, jitter_rad: float = 0.0) -> tuple[History, Goals]:
    """n drones on a 40 m circle, each flying to the antipodal point: paths cross at the centre."""
    bodies, goals = [], {}
    for i in range(n):
        a = 2 * math.pi * i / n + jitter_rad * i
        bodies.append(Body(i + 1, 40.0 * math.cos(a), 40.0 * math.sin(a), 20.0))
        goals[i + 1] = (-40.0 * math.cos(a), -40.0 * math.sin(a), 20.0)
    h = simulate(
        bodies,
        lambda t, b: Objective.goto(*goals[b.drone_id], cruise_speed_m_s=speed),
        duration,
        dt_s=DT_S,
        tau_s=TAU_S,
        delay_ticks=DELAY,
    )
    return h, goals


def arrival_errors_m(h: History, goals: Goals) -> list[float]:
    last = h.pose_array()[-1]
    return [math.dist(last[i, :3], goals[i + 1]) for i in range(last.shape[0])]


@pytest.mark.parametrize(
    ("n", "speed", "duration", "jitter"),
    [
        (2, 5.0, 30.0, 0.0),
        (2, 8.0, 30.0, 0.0),
        (3, 5.0, 30.0, 0.0),
        (3, 8.0, 30.0, 0.01),
        (10, 5.0, 75.0, 0.0),
        (10, 8.0, 60.0, 0.01),
    ],
)
def test_swap_through_the_centre(n: int, speed: float, duration: float, jitter: float) -> None:
    h, goals = swap(n, speed, duration, jitter)
    bound = pair_separation_bound_m(PARAMS, speed, TAU_S, DT_S, DELAY)
    assert bound > 0.2 * PARAMS.sigma_ca_m
    assert h.min_pairwise_distance_m() >= bound
    assert max(arrival_errors_m(h, goals)) < 1.0
    commands = np.array(h.commands)
    assert np.isfinite(commands).all()
    assert np.hypot(commands[..., 0], commands[..., 1]).max() <= 8.0 + 1e-9
    assert any(o.diagnostics.collision_ids for tick in h.outputs for o in tick)  # it was needed


def test_crossing_patrol_lanes() -> None:
    """Three lanes crossing at one point at one instant; afterwards each is back on its lane."""
    speed = 5.0
    headings = [0.0, 2 * math.pi / 3, 4 * math.pi / 3]

    def ref(t: float, heading: float) -> Reference:
        s = speed * t - 60.0  # at the crossing at t = 12 s
        return Reference(
            s * math.cos(heading),
            s * math.sin(heading),
            20.0,
            speed * math.cos(heading),
            speed * math.sin(heading),
        )

    bodies = [
        Body(i + 1, -60.0 * math.cos(hd), -60.0 * math.sin(hd), 20.0, hd)
        for i, hd in enumerate(headings)
    ]
    h = simulate(
        bodies,
        lambda t, b: Objective.track(ref(t, headings[b.drone_id - 1])),
        40.0,
        DT_S,
        TAU_S,
        DELAY,
    )
    assert h.min_pairwise_distance_m() >= pair_separation_bound_m(PARAMS, speed, TAU_S, DT_S, DELAY)
    last = h.pose_array()[-1]
    for i, hd in enumerate(headings):
        r = ref(h.t_s[-1], hd)
        assert math.dist(last[i, :3], (r.x_m, r.y_m, r.z_m)) < 0.1


def test_exact_kinematics_hold_a_tighter_separation() -> None:
    """With p_dot = u exactly and fresh data, a head-on pair stalls inside the activation ramp."""
    bodies = [Body(1, -40.0, 0.0, 20.0), Body(2, 40.0, 0.0, 20.0)]
    goals = {1: (40.0, 0.0, 20.0), 2: (-40.0, 0.0, 20.0)}
    h = simulate(
        bodies,
        lambda t, b: Objective.goto(*goals[b.drone_id], cruise_speed_m_s=5.0),
        30.0,
        DT_S,
        0.0,
        0,
    )
    assert h.min_pairwise_distance_m() >= PARAMS.sigma_ca_m - PARAMS.ca_ramp_m
    assert max(arrival_errors_m(h, goals)) < 1.0


def test_coincident_and_collinear_starts_separate_without_nan() -> None:
    """Two drones on the same spot and a third on their line, all told to hold that spot."""
    bodies = [Body(1, 0.0, 0.0, 20.0), Body(2, 0.0, 0.0, 20.0), Body(3, 4.0, 0.0, 20.0)]
    h = simulate(bodies, lambda t, b: Objective.hold(0.0, 0.0, 20.0), 40.0, DT_S, TAU_S, DELAY)
    assert np.isfinite(np.array(h.commands)).all() and np.isfinite(h.pose_array()).all()
    assert all(not o.diagnostics.faults for tick in h.outputs for o in tick)
    last = h.pose_array()[-1]
    distances = [math.dist(last[i, :3], last[j, :3]) for i, j in ((0, 1), (0, 2), (1, 2))]
    assert min(distances) >= PARAMS.sigma_ca_m - PARAMS.ca_ramp_m


@pytest.mark.parametrize("speed", [5.0, 8.0])
def test_squeezed_from_both_sides_and_all_to_one_point(speed: float) -> None:
    """The cases the pair argument does not cover: a drone held at a point with two teammates
    flying at it from opposite sides, and six drones all sent to the same point."""
    bound = pair_separation_bound_m(PARAMS, speed, TAU_S, DT_S, DELAY)
    line = [Body(1, -40.0, 0.0, 20.0), Body(2, 0.0, 0.0, 20.0), Body(3, 40.0, 0.0, 20.0)]
    star = [
        Body(i + 1, 40 * math.cos(i * math.pi / 3), 40 * math.sin(i * math.pi / 3), 20.0)
        for i in range(6)
    ]
    for bodies in (line, star):
        h = simulate(
            bodies,
            lambda t, b: Objective.goto(0.0, 0.0, 20.0, cruise_speed_m_s=speed),
            40.0,
            DT_S,
            TAU_S,
            DELAY,
        )
        assert h.min_pairwise_distance_m() >= bound
        assert np.isfinite(np.array(h.commands)).all()
