"""The ring around a target: radius and altitude (shape), equal bearing gaps (spacing).

Shape, 2-D: sigma = [rho, z] with rho = ||p_xy - c|| the horizontal range to the target,
J = [[e_r^T, 0, 0], [0, 0, 1, 0]], v = [k_r (R - rho) + e_r . v_T, k_z (z_ring - z)], the radial
approach speed capped at `max_speed_m_s` (so a drone arriving from far away comes in at a cruise
speed, not at the vehicle's limit, which keeps the collision-avoidance bound of docs/controller.md).

Spacing, 1-D: sigma = theta = atan2(y - y_c, x - x_c), the drone's bearing seen from the target,
J = [-sin(theta) / rho, cos(theta) / rho, 0, 0]. Cyclic pursuit with the two angular neighbours
(the next ring member counter-clockwise, "ahead", and clockwise, "behind"):
theta_dot_d = omega_ring + k (gap_ahead - gap_behind) / 2 (+ the target's motion), the resulting
tangential speed rho theta_dot capped at `max_speed_m_s`. The gaps
converge to 2 pi / n and never close (a shrinking gap slows the drone behind and speeds the one
ahead), so the drones keep their order by bearing and do not cross.
The rows of the two tasks are mutually orthogonal (radial, vertical, tangential).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companion.control.tasks.base import E3, TaskTerm, tie_break_direction_rad
from companion.control.types import Target, Vec4

TWO_PI = 2.0 * math.pi
CENTRE_M = 1e-6
SAME_BEARING_RAD = 1e-9


def ring_gaps_rad(
    own_id: int, theta_rad: float, members: Sequence[tuple[int, float]]
) -> tuple[float, float]:
    """(gap_ahead, gap_behind) in (0, 2 pi] from our bearing to the members' (id, bearing).

    Equal bearings are ordered by id (the lower id is taken to be behind) so that two drones on
    the same bearing still split. With no members both gaps are 2 pi.
    """
    if not members:
        return TWO_PI, TWO_PI
    ahead = TWO_PI
    behind = TWO_PI
    for member_id, theta_j in members:
        d = (theta_j - theta_rad) % TWO_PI
        if d < SAME_BEARING_RAD or TWO_PI - d < SAME_BEARING_RAD:
            d = SAME_BEARING_RAD if own_id < member_id else TWO_PI - SAME_BEARING_RAD
        ahead = min(ahead, d)
        behind = min(behind, TWO_PI - d)
    return ahead, behind


def ring_slot_xy(
    target: Target, radius_m: float, own_id: int, x_m: float, y_m: float,
    members: Sequence[tuple[int, float]],
) -> tuple[float, float]:
    """The point of the ring the spacing law leads this drone to if the members hold still: its
    bearing plus half the gap imbalance."""
    theta = math.atan2(y_m - target.y_m, x_m - target.x_m)
    ahead, behind = ring_gaps_rad(own_id, theta, members)
    slot = theta + 0.5 * (ahead - behind)
    return target.x_m + radius_m * math.cos(slot), target.y_m + radius_m * math.sin(slot)


class RingShapeTask:
    """Range `radius_m` from the target, altitude `altitude_m` (absolute z).

    `approach` = (b, vx, vy): blend the radial rate with weight b in [0, 1] towards the radial
    part of the horizontal velocity (vx, vy) (the straight flight to the slot, see the
    supervisor); b = 0 is the plain ring task.
    """

    dim = 2
    __slots__ = (
        "altitude_m",
        "approach",
        "k_alt_1_s",
        "k_radius_1_s",
        "max_speed_m_s",
        "name",
        "own_id",
        "radius_m",
        "target",
    )

    def __init__(
        self,
        target: Target,
        radius_m: float,
        altitude_m: float,
        own_id: int = 0,
        k_radius_1_s: float = 0.8,
        k_alt_1_s: float = 1.0,
        max_speed_m_s: float = 5.0,
        name: str = "ring_shape",
        approach: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        self.name = name
        self.approach = approach
        self.max_speed_m_s = max_speed_m_s
        self.target = target
        self.radius_m = radius_m
        self.altitude_m = altitude_m
        self.own_id = own_id
        self.k_radius_1_s = k_radius_1_s
        self.k_alt_1_s = k_alt_1_s

    def _radial(self, p: Vec4) -> tuple[float, float, float]:
        dx, dy = p[0] - self.target.x_m, p[1] - self.target.y_m
        rho = math.hypot(dx, dy)
        if rho > CENTRE_M:
            return rho, dx / rho, dy / rho
        theta = tie_break_direction_rad(self.own_id, self.own_id)
        return rho, math.cos(theta), math.sin(theta)

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (self._radial(p)[0], p[2])

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        _, ex, ey = self._radial(p)
        return ((ex, ey, 0.0, 0.0), E3)

    def term(self, p: Vec4) -> TaskTerm:
        rho, ex, ey = self._radial(p)
        e_r = self.radius_m - rho
        e_z = self.altitude_m - p[2]
        target_radial = ex * self.target.vx_m_s + ey * self.target.vy_m_s
        cap = self.max_speed_m_s
        radial = min(cap, max(-cap, self.k_radius_1_s * e_r)) + target_radial
        b, vx, vy = self.approach
        if b > 0.0:
            radial += b * (ex * vx + ey * vy - radial)
        return TaskTerm(
            self.name,
            ((ex, ey, 0.0, 0.0), E3),
            (radial, self.k_alt_1_s * e_z),
            (e_r, e_z),
            1.0,
            True,
        )


class RingSpacingTask:
    """Equal bearing gaps to the ring members `members` = ((id, bearing_rad), ...)."""

    dim = 1
    __slots__ = (
        "approach",
        "k_1_s",
        "max_speed_m_s",
        "members",
        "name",
        "omega_rad_s",
        "own_id",
        "target",
    )

    def __init__(
        self,
        target: Target,
        own_id: int,
        members: Sequence[tuple[int, float]],
        omega_rad_s: float = 0.0,
        k_1_s: float = 0.4,
        max_speed_m_s: float = 5.0,
        name: str = "ring_spacing",
        approach: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """`approach` as for `RingShapeTask`, on the tangential part of (vx, vy)."""
        self.name = name
        self.approach = approach
        self.max_speed_m_s = max_speed_m_s
        self.target = target
        self.own_id = own_id
        self.members = members
        self.omega_rad_s = omega_rad_s
        self.k_1_s = k_1_s

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (math.atan2(p[1] - self.target.y_m, p[0] - self.target.x_m),)

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        dx, dy = p[0] - self.target.x_m, p[1] - self.target.y_m
        rho2 = dx * dx + dy * dy
        if rho2 <= CENTRE_M * CENTRE_M:
            return ((0.0, 0.0, 0.0, 0.0),)
        return ((-dy / rho2, dx / rho2, 0.0, 0.0),)

    def term(self, p: Vec4) -> TaskTerm:
        dx, dy = p[0] - self.target.x_m, p[1] - self.target.y_m
        rho2 = dx * dx + dy * dy
        theta = math.atan2(dy, dx)
        ahead, behind = ring_gaps_rad(self.own_id, theta, self.members)
        imbalance = 0.5 * (ahead - behind)
        if rho2 <= CENTRE_M * CENTRE_M:  # at the centre the bearing is undefined: no row
            return TaskTerm(self.name, ((0.0, 0.0, 0.0, 0.0),), (0.0,), (imbalance,))
        target_angular = (dx * self.target.vy_m_s - dy * self.target.vx_m_s) / rho2
        cap = self.max_speed_m_s / math.sqrt(rho2)  # tangential speed cap, as an angular rate
        pursuit = min(cap, max(-cap, self.omega_rad_s + self.k_1_s * imbalance))
        rate = pursuit + target_angular
        b, vx, vy = self.approach
        if b > 0.0:
            rate += b * ((dx * vy - dy * vx) / rho2 - rate)
        return TaskTerm(self.name, ((-dy / rho2, dx / rho2, 0.0, 0.0),), (rate,), (imbalance,))
