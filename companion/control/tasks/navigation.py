"""Guided navigation: position tracking of w(t) and yaw, as two separate tasks.

Departure from the paper (eqs. 8-11): the paper uses the scalar eta = ||w - p||^2 over
[x, y, z, psi] (adding m^2 to rad^2), writes its Jacobian with the wrong sign, and then uses
u = w_dot + K (w - p), which is the velocity of the *vector* task sigma = p, not of the scalar
one. We use the vector task throughout: sigma = [x, y, z], J = [I_3 | 0], v = w_dot + k (w - p).
Its Jacobian never vanishes, so there is no singularity at the goal (the scalar task's
J = 2 (p - w)^T goes to zero there). Yaw is its own 1-D task sigma = psi, so metres and radians
are never summed.
"""

from __future__ import annotations

import math

from companion.control.tasks.base import E1, E2, E3, E4, TaskTerm
from companion.control.types import Vec4
from swarmcore.frames import wrap_pi


class PositionTask:
    """sigma = [x, y, z]; rate = w_dot + k (w - p), its norm capped at `max_speed_m_s` if given.

    The cap (GOTO) scales the whole vector, so the drone flies straight at the goal.
    """

    dim = 3
    __slots__ = ("k_1_s", "max_speed_m_s", "name", "w", "w_dot")

    def __init__(
        self,
        w: tuple[float, float, float],
        w_dot: tuple[float, float, float] = (0.0, 0.0, 0.0),
        k_1_s: float = 1.0,
        max_speed_m_s: float | None = None,
        name: str = "position",
    ) -> None:
        self.name = name
        self.w = w
        self.w_dot = w_dot
        self.k_1_s = k_1_s
        self.max_speed_m_s = max_speed_m_s

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (p[0], p[1], p[2])

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        return (E1, E2, E3)

    def term(self, p: Vec4) -> TaskTerm:
        ex, ey, ez = self.w[0] - p[0], self.w[1] - p[1], self.w[2] - p[2]
        k = self.k_1_s
        vx, vy, vz = self.w_dot[0] + k * ex, self.w_dot[1] + k * ey, self.w_dot[2] + k * ez
        cap = self.max_speed_m_s
        if cap is not None:
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            if speed > cap:
                s = cap / speed
                vx, vy, vz = vx * s, vy * s, vz * s
        return TaskTerm(self.name, (E1, E2, E3), (vx, vy, vz), (ex, ey, ez), 1.0, True)


class YawTask:
    """sigma = psi; rate = psi_dot_d + k wrap(psi_d - psi) (the error wrapped to [-pi, pi))."""

    dim = 1
    __slots__ = ("k_1_s", "name", "yaw_d_rad", "yaw_rate_d_rad_s")

    def __init__(
        self, yaw_d_rad: float, yaw_rate_d_rad_s: float = 0.0, k_1_s: float = 1.5, name: str = "yaw"
    ) -> None:
        self.name = name
        self.yaw_d_rad = yaw_d_rad
        self.yaw_rate_d_rad_s = yaw_rate_d_rad_s
        self.k_1_s = k_1_s

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (p[3],)

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        return (E4,)

    def term(self, p: Vec4) -> TaskTerm:
        e = wrap_pi(self.yaw_d_rad - p[3])
        rate = self.yaw_rate_d_rad_s + self.k_1_s * e
        return TaskTerm(self.name, (E4,), (rate,), (e,), 1.0, True)
