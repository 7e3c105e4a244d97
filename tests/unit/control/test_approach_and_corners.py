"""The ring approach goes straight at the slot; TRACK anticipates the lane-end turns.

Both closed loop on a small lagging point mass (velocity through a first-order lag after a
dead time, as the real autopilots respond: slower than the command)."""

from __future__ import annotations

import math

import pytest

from companion.control import (
    Controller,
    ControllerParams,
    Neighbour,
    Objective,
    OwnState,
    Reference,
    RingSpec,
    Snapshot,
    Target,
)
from companion.control.tasks.ring import ring_slot_xy
from companion.motion import VelocityEnvelope
from swarmcore.plan import Trajectory

DT_S = 0.05
LIMITS = VelocityEnvelope()


class LaggingVehicle:
    def __init__(self, x_m: float, y_m: float, tau_s: float = 0.6, delay_ticks: int = 2) -> None:
        self.x, self.y, self.vx, self.vy = x_m, y_m, 0.0, 0.0
        self.tau_s = tau_s
        self.queue = [(0.0, 0.0)] * delay_ticks

    def own(self) -> OwnState:
        return OwnState(self.x, self.y, 20.0, 0.0, self.vx, self.vy, 0.0)

    def step(self, ux: float, uy: float) -> None:
        self.queue.append((ux, uy))
        cx, cy = self.queue.pop(0)
        self.vx += (cx - self.vx) * DT_S / self.tau_s
        self.vy += (cy - self.vy) * DT_S / self.tau_s
        self.x += self.vx * DT_S
        self.y += self.vy * DT_S


TARGET = Target(26.4166, 72.2725, 0.0)


def test_the_slot_is_the_bearing_plus_half_the_gap_imbalance() -> None:
    # members at bearings pi (west) and -pi/2 (south); we are east: the slot is north-east
    members = [(1, math.pi), (3, -0.5 * math.pi)]
    x, y = ring_slot_xy(TARGET, 10.0, 2, TARGET.x_m + 30.0, TARGET.y_m, members)
    # ahead (ccw) to pi: pi; behind (cw) to -pi/2: pi/2; slot bearing 0 + (pi - pi/2)/2 = pi/4
    assert math.atan2(y - TARGET.y_m, x - TARGET.x_m) == pytest.approx(math.pi / 4)
    assert math.hypot(x - TARGET.x_m, y - TARGET.y_m) == pytest.approx(10.0)


def _ring_path(params: ControllerParams) -> tuple[float, float, tuple[float, float]]:
    """Drone 2 arrives 30 m east of the target (the mission's switch from GOTO to RING) while
    drone 1 holds the west and drone 3 the south-west of the ring: its path length, the
    straight line from its start to where it settles, and that point."""
    ctl = Controller(params)
    vehicle = LaggingVehicle(TARGET.x_m + 30.0, TARGET.y_m)
    vehicle.vx = -5.0  # arriving at the GOTO's cruise speed
    others = (
        Neighbour(1, TARGET.x_m - 10.0, TARGET.y_m, 20.0),
        Neighbour(3, TARGET.x_m + 10.0 * math.cos(-2.1), TARGET.y_m + 10.0 * math.sin(-2.1), 20.0),
    )
    ring = RingSpec(10.0, 20.0, member_ids=frozenset({1, 3}))
    start = (vehicle.x, vehicle.y)
    path = 0.0
    for i in range(int(60.0 / DT_S)):
        snap = Snapshot(i * DT_S, 2, vehicle.own(), Objective.ring_around(TARGET, ring), others,
                        None, LIMITS)
        u = ctl.step(snap).command
        x0, y0 = vehicle.x, vehicle.y
        vehicle.step(u.vx_m_s, u.vy_m_s)
        path += math.hypot(vehicle.x - x0, vehicle.y - y0)
    end = (vehicle.x, vehicle.y)
    return path, math.dist(start, end), end


def test_the_recruit_flies_straight_to_its_ring_slot() -> None:
    path, straight, end = _ring_path(ControllerParams())
    assert path <= 1.1 * straight
    assert math.hypot(end[0] - TARGET.x_m, end[1] - TARGET.y_m) == pytest.approx(10.0, abs=0.3)
    # the slot is in the middle of the large gap, from drone 3 (-2.1 rad) on to drone 1 (pi)
    bearing = math.atan2(end[1] - TARGET.y_m, end[0] - TARGET.x_m)
    gap_mid = 0.5 * (-2.1 + math.pi)
    assert math.remainder(bearing - gap_mid, 2.0 * math.pi) == pytest.approx(0.0, abs=0.1)


def test_the_straight_approach_is_shorter_than_the_ring_tasks_alone() -> None:
    direct, _, _ = _ring_path(ControllerParams())
    # a far blend start beyond the drone's 30 m: the ring tasks alone (the former behaviour)
    spiral, _, _ = _ring_path(ControllerParams(ring_approach_near_m=100.0,
                                               ring_approach_far_m=101.0))
    assert direct < spiral


LANES = Trajectory(knots=[
    (0.0, 0.0, 0.0, 20.0, 0.0, 0.0),
    (5.0, 12.5, 0.0, 20.0, 0.0, 5.0),
    (20.0, 87.5, 0.0, 20.0, 0.0, 5.0),
    (25.0, 100.0, 0.0, 20.0, 0.0, 0.0),
    (28.0, 100.0, 0.0, 20.0, 1.5708, 0.0),
    (31.0, 100.0, 7.5, 20.0, 1.5708, 5.0),
    (34.0, 100.0, 15.0, 20.0, 1.5708, 0.0),
    (37.0, 100.0, 15.0, 20.0, 3.1416, 0.0),
    (42.0, 87.5, 15.0, 20.0, 3.1416, 5.0),
    (57.0, 12.5, 15.0, 20.0, 3.1416, 5.0),
    (62.0, 0.0, 15.0, 20.0, 3.1416, 0.0),
])  # fmt: skip
"""A lane, its end (decelerate to rest, turn, a short cross lane), the next lane back: the
shape of the planner's patrol (stops at lane ends at 1 m/s^2)."""


def _tracking_errors(lead_s: float, tau_s: float) -> list[float]:
    ctl = Controller(ControllerParams(track_lead_s=lead_s))
    vehicle = LaggingVehicle(0.0, 0.0, tau_s=tau_s)
    errors = []
    for i in range(int(62.0 / DT_S)):
        t = i * DT_S
        (x, y, z, _), (vx, vy, vz, _) = LANES.sample(t)
        snap = Snapshot(t, 1, vehicle.own(), Objective.track(Reference(x, y, z, vx, vy, vz)),
                        (), None, LIMITS)
        u = ctl.step(snap).command
        vehicle.step(u.vx_m_s, u.vy_m_s)
        (x, y, _, _), _ = LANES.sample(t + DT_S)
        errors.append(math.hypot(vehicle.x - x, vehicle.y - y))
    return errors


def _p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[int(0.95 * (len(ordered) - 1))]


@pytest.mark.parametrize("tau_s", [0.3, 0.6])
def test_corners_are_anticipated(tau_s: float) -> None:
    """The lead on the reference's acceleration shrinks the error where the lanes end: at the
    vehicle's lag the worst error drops by more than half."""
    plain = _tracking_errors(0.0, tau_s)
    led = _tracking_errors(tau_s, tau_s)
    assert max(led) < 0.5 * max(plain)
    assert _p95(led) < _p95(plain)
    assert max(led) < 0.3


def test_the_lead_needs_consecutive_ticks_and_is_capped() -> None:
    """A reference seen after a long gap (a stalled tick, a new leg) gives no acceleration; a
    velocity jump is taken as at most `track_lead_max_accel_m_s2`."""
    params = ControllerParams(track_lead_s=0.3, track_gain_rate_1_m_s=0.0)
    ctl = Controller(params)
    own = OwnState(0.0, 0.0, 20.0, 0.0)

    def vx(t_s: float, ref_vx: float) -> float:
        snap = Snapshot(t_s, 1, own, Objective.track(Reference(0.0, 0.0, 20.0, ref_vx)), (),
                        None, LIMITS)
        return ctl.step(snap).command.vx_m_s

    assert vx(0.0, 0.0) == 0.0
    assert vx(0.05, 0.1) == pytest.approx(0.1 + 0.3 * 0.1 / 0.05)  # w_dot + lead w_ddot
    assert vx(5.0, 2.0) == pytest.approx(2.0)  # 4.95 s later: no acceleration from that
    assert vx(5.05, 4.0) == pytest.approx(4.0 + 0.3 * params.track_lead_max_accel_m_s2)


class DeficitVehicle(LaggingVehicle):
    """Settles at `ratio` of the commanded velocity (PX4's velocity PID against drag, before
    its integrator catches up, in the simplest form)."""

    ratio = 0.8

    def step(self, ux: float, uy: float) -> None:
        super().step(self.ratio * ux, self.ratio * uy)


def _lane_lag_m(rate_1_m_s: float) -> float:
    ctl = Controller(ControllerParams(track_gain_rate_1_m_s=rate_1_m_s))
    vehicle = DeficitVehicle(0.0, 0.0)
    vehicle.vx = 4.0
    for i in range(int(60.0 / DT_S)):
        t = i * DT_S
        ref = Reference(5.0 * t, 0.0, 20.0, 5.0, 0.0, 0.0)
        u = ctl.step(Snapshot(t, 1, vehicle.own(), Objective.track(ref), (), None, LIMITS))
        vehicle.step(u.command.vx_m_s, u.command.vy_m_s)
    return 5.0 * 60.0 - vehicle.x  # the reference at the time the vehicle has reached


def test_a_vehicle_short_of_its_command_is_caught_up_along_the_lane() -> None:
    """Without adaptation a vehicle reaching 0.8 of the command lags k^-1 x 0.25 x 5 m/s =
    1.25 m along a straight lane; the adapted feed-forward gain (c -> 0.25) removes it."""
    assert _lane_lag_m(0.0) == pytest.approx(1.25, abs=0.05)
    assert abs(_lane_lag_m(ControllerParams().track_gain_rate_1_m_s)) < 0.1
