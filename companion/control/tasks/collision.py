"""Collision avoidance: one 1-D task per close neighbour (standard form, not the paper's).

sigma = ||p_i - p_l|| (3-D distance, m), J = [r^T, 0] with r = (p_i - p_l) / sigma.
Desired rate v = max(0, r . v_l) + lambda (sigma_CA - sigma): the desired separation is sigma_CA
itself, so the push is zero at the activation distance and grows linearly as the drones close
in; the neighbour's velocity along r is added when it is closing in on us.

Departures from the paper (eqs. 13-16): its J_CA carries an extra ||d||^2 factor (units m^3) and
the wrong sign, and u_CA = p_l_dot - chi K (p_l - p_i) pushes hardest when the drones are far
apart and jumps when chi switches on. Here the activation is smooth: a(sigma) = smoothstep(
(sigma_CA - sigma) / ramp), 0 at sigma_CA, 1 at sigma_CA - ramp, and the composer scales both
the task's contribution and its projector by a, so u is continuous at the boundary.
Only the closing part of the neighbour's velocity is used: adding a receding neighbour's
velocity too would make two drones running this same law cancel each other's push.

Coincident drones (sigma ~ 0): r is undefined; a horizontal direction that depends only on the
pair of ids is used, with opposite signs for the two drones, so they split apart.
"""

from __future__ import annotations

import math

from companion.control.tasks.base import TaskTerm, smoothstep, tie_break_direction_rad
from companion.control.types import Vec4

COINCIDENT_M = 1e-6


class CollisionTask:
    """Keep away from neighbour `neighbour_id` at (x, y, z) moving at (vx, vy, vz)."""

    dim = 1
    __slots__ = (
        "k_1_s",
        "n_pos",
        "n_vel",
        "name",
        "neighbour_id",
        "own_id",
        "ramp_m",
        "sigma_ca_m",
    )

    def __init__(
        self,
        own_id: int,
        neighbour_id: int,
        n_pos: tuple[float, float, float],
        n_vel: tuple[float, float, float],
        sigma_ca_m: float = 10.0,
        k_1_s: float = 2.0,
        ramp_m: float = 1.5,
    ) -> None:
        self.name = f"collision:{neighbour_id}"
        self.own_id = own_id
        self.neighbour_id = neighbour_id
        self.n_pos = n_pos
        self.n_vel = n_vel
        self.sigma_ca_m = sigma_ca_m
        self.k_1_s = k_1_s
        self.ramp_m = ramp_m

    def _direction(self, p: Vec4) -> tuple[float, float, float, float]:
        """(sigma, rx, ry, rz): distance and unit vector from the neighbour to us."""
        dx, dy, dz = p[0] - self.n_pos[0], p[1] - self.n_pos[1], p[2] - self.n_pos[2]
        sigma = math.sqrt(dx * dx + dy * dy + dz * dz)
        if sigma > COINCIDENT_M:
            return sigma, dx / sigma, dy / sigma, dz / sigma
        theta = tie_break_direction_rad(self.own_id, self.neighbour_id)
        sign = 1.0 if self.own_id < self.neighbour_id else -1.0
        return sigma, sign * math.cos(theta), sign * math.sin(theta), 0.0

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (self._direction(p)[0],)

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        _, rx, ry, rz = self._direction(p)
        return ((rx, ry, rz, 0.0),)

    def activation(self, sigma_m: float) -> float:
        return smoothstep((self.sigma_ca_m - sigma_m) / self.ramp_m)

    def term(self, p: Vec4) -> TaskTerm:
        sigma, rx, ry, rz = self._direction(p)
        closing = rx * self.n_vel[0] + ry * self.n_vel[1] + rz * self.n_vel[2]
        depth = self.sigma_ca_m - sigma
        rate = max(closing, 0.0) + self.k_1_s * max(depth, 0.0)
        row = (rx, ry, rz, 0.0)
        return TaskTerm(self.name, (row,), (rate,), (depth,), self.activation(sigma), True)


class YieldTask:
    """Break head-on deadlocks: while collision tasks are active, move sideways at `speed_m_s`.

    Two drones flying straight at each other want velocities exactly along r, which collision
    avoidance projects out: they stop face to face and stay there (and n drones swapping places
    through a common centre jam the same way). A 1-D velocity task below the collision tasks
    adds a sideways motion along t = e_z x r (each drone keeps the other on its left, a
    roundabout rule both drones of a pair apply consistently), summed over the close neighbours
    weighted by their activations: sigma = t . p with t fixed for the tick, J = [t, 0], rate =
    `speed_m_s`, activation = the largest collision activation. Not in the paper.
    """

    dim = 1
    __slots__ = ("activation_value", "direction", "name", "speed_m_s")

    def __init__(
        self, direction: tuple[float, float], activation: float, speed_m_s: float = 1.5
    ) -> None:
        self.name = "yield"
        self.direction = direction
        self.activation_value = activation
        self.speed_m_s = speed_m_s

    @classmethod
    def from_collisions(
        cls, tasks: list[CollisionTask], p: Vec4, speed_m_s: float
    ) -> YieldTask | None:
        tx = ty = 0.0
        top = 0.0
        for task in tasks:
            sigma, rx, ry, _ = task._direction(p)
            a = task.activation(sigma)
            top = max(top, a)
            tx -= a * ry  # e_z x r = (-ry, rx)
            ty += a * rx
        n = math.hypot(tx, ty)
        if top <= 0.0 or n < 1e-6:
            return None
        return cls((tx / n, ty / n), top, speed_m_s)

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (self.direction[0] * p[0] + self.direction[1] * p[1],)

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        return ((self.direction[0], self.direction[1], 0.0, 0.0),)

    def term(self, p: Vec4) -> TaskTerm:
        row = (self.direction[0], self.direction[1], 0.0, 0.0)
        return TaskTerm(self.name, (row,), (self.speed_m_s,), (0.0,), self.activation_value, True)
