"""Closed loop, one drone: a lawnmower patrol and the paper's 5 deg/s orbit, in simulated time.

Vehicle model: velocity follows the command with a 0.3 s first-order lag, 20 Hz control.
Bounds (stated in docs/controller.md): on the straight parts of the lanes (from 5 s after a
turn) the position error stays below 0.01 m; at the 90 deg turns the reference's velocity jumps
by 5 m/s and the error peaks below 2 m, back under 0.01 m within 5 s. On the orbit (R = 15 m,
5 deg/s), from 10 s on: radius error below 0.05 m, altitude error below 0.05 m, and the camera
within 0.1 deg of the target in yaw, the gimbal pitch exact.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from companion.control import Objective, Reference, Target, orbit_reference
from companion.control.tasks.camera import bearing_rad, gimbal_pitch_rad

from .sim import Body, simulate

SPEED_M_S = 5.0
ALT_M = 20.0


def lawnmower(
    width_m: float = 200.0, lanes: int = 3, spacing_m: float = 40.0
) -> list[tuple[float, float]]:
    points = []
    for k in range(lanes):
        y = k * spacing_m
        xs = (0.0, width_m) if k % 2 == 0 else (width_m, 0.0)
        points += [(xs[0], y), (xs[1], y)]
    return points


def reference_on(points: list[tuple[float, float]], t_s: float) -> tuple[Reference, float]:
    """w(t) along the polyline at SPEED_M_S; also the time since the last corner."""
    s = SPEED_M_S * t_s
    since = t_s
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        length = math.hypot(x1 - x0, y1 - y0)
        if s <= length:
            ux, uy = (x1 - x0) / length, (y1 - y0) / length
            return Reference(x0 + s * ux, y0 + s * uy, ALT_M, SPEED_M_S * ux, SPEED_M_S * uy), since
        s -= length
        since = s / SPEED_M_S
    x, y = points[-1]
    return Reference(x, y, ALT_M), since


def test_lawnmower_lanes() -> None:
    points = lawnmower()
    total_m = sum(math.dist(a, b) for a, b in itertools.pairwise(points))
    duration = total_m / SPEED_M_S + 10.0
    body = Body(1, points[0][0], points[0][1], ALT_M, yaw_rad=0.0)
    h = simulate(
        [body], lambda t, b: Objective.track(reference_on(points, t)[0]), duration, tau_s=0.3
    )
    errors, since = [], []
    for t, pose in zip(h.t_s, h.poses, strict=True):
        ref, s = reference_on(points, t)
        errors.append(math.dist(pose[0, :3], (ref.x_m, ref.y_m, ref.z_m)))
        since.append(s)
    errors_a, since_a = np.array(errors), np.array(since)
    straight = since_a >= 5.0
    assert errors_a[straight].max() < 0.01
    assert errors_a.max() < 2.0
    assert errors_a[-1] < 0.01
    # the camera (heading) looks along the lane on the straights
    yaw = h.pose_array()[:, 0, 3]
    t_mid_lane = 20.0  # first lane, heading east
    assert abs(math.remainder(yaw[round(t_mid_lane / 0.05)], 2 * math.pi)) < math.radians(1.0)
    assert all(o[0].diagnostics.faults == () for o in h.outputs)


def test_orbit_5_deg_s() -> None:
    target = Target(26.4166, 72.2725, 0.0)
    radius, omega = 15.0, math.radians(5.0)

    def objective(t: float, b: Body) -> Objective:
        return Objective.orbit(
            orbit_reference(target.x_m, target.y_m, ALT_M, radius, omega, t), target
        )

    body = Body(1, target.x_m + radius, target.y_m, ALT_M, yaw_rad=0.0)
    h = simulate([body], objective, 80.0, tau_s=0.3)  # more than one 72 s turn
    poses = h.pose_array()[:, 0]
    settled = np.array(h.t_s) >= 10.0
    rho = np.hypot(poses[:, 0] - target.x_m, poses[:, 1] - target.y_m)
    assert np.abs(rho[settled] - radius).max() < 0.05
    assert np.abs(poses[settled, 2] - ALT_M).max() < 0.05
    yaw_error = [
        abs(math.remainder(bearing_rad(p[0], p[1], target) - p[3], 2 * math.pi))
        for p in poses[settled]
    ]
    assert max(yaw_error) < math.radians(0.1)
    for out, p in zip(h.outputs, poses, strict=True):
        assert out[0].gimbal_pitch_rad == gimbal_pitch_rad(p[0], p[1], p[2], target)
    # a full turn: the bearing seen from the target swept 2 pi in 72 s
    theta = np.unwrap(np.arctan2(poses[:, 1] - target.y_m, poses[:, 0] - target.x_m))
    assert abs(theta[round(72.0 / 0.05)] - theta[0] - math.tau) < math.radians(1.0)
