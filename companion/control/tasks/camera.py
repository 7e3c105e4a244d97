"""Camera pointing: yaw (and the gimbal pitch) aimed at the target.

sigma = psi (J = e4), the desired yaw is the bearing from the drone to the target,
beta(p) = atan2(y_T - y, x_T - x), and the desired rate carries the bearing's own rate from the
drone's measured velocity and the target's velocity (feed-forward), so the camera keeps the
target centred while the drone orbits: v = beta_dot + k wrap(beta - psi). The gimbal pitch is not
part of u; `gimbal_pitch_rad` is reported with the command for the vehicle layer to apply.
"""

from __future__ import annotations

import math

from companion.control.tasks.base import E4, TaskTerm
from companion.control.types import Target, Vec4
from swarmcore.frames import wrap_pi

# Below this horizontal range the bearing is ill-defined: the feed-forward uses this range
# instead and the yaw feedback fades out linearly (no blow-up directly above the target).
MIN_RANGE_M = 1.0


def bearing_rad(x_m: float, y_m: float, target: Target) -> float:
    """Horizontal direction from (x, y) to the target, CCW from east."""
    return math.atan2(target.y_m - y_m, target.x_m - x_m)


def bearing_rate_rad_s(
    x_m: float, y_m: float, vx_m_s: float, vy_m_s: float, target: Target
) -> float:
    """d/dt of `bearing_rad` for a drone moving at (vx, vy) and the target at its velocity."""
    dx, dy = target.x_m - x_m, target.y_m - y_m
    rvx, rvy = target.vx_m_s - vx_m_s, target.vy_m_s - vy_m_s
    rho2 = max(dx * dx + dy * dy, MIN_RANGE_M * MIN_RANGE_M)
    return (dx * rvy - dy * rvx) / rho2


def gimbal_pitch_rad(x_m: float, y_m: float, z_m: float, target: Target) -> float:
    """Camera pitch that looks at the target: 0 at the horizon, -pi/2 straight down."""
    rho = math.hypot(target.x_m - x_m, target.y_m - y_m)
    return math.atan2(target.z_m - z_m, rho)


class CameraYawTask:
    """Yaw the camera onto the target; `vx_m_s`, `vy_m_s` are the drone's measured velocity."""

    dim = 1
    __slots__ = ("k_1_s", "name", "target", "vx_m_s", "vy_m_s")

    def __init__(
        self,
        target: Target,
        vx_m_s: float,
        vy_m_s: float,
        k_1_s: float = 1.5,
        name: str = "camera",
    ) -> None:
        self.name = name
        self.target = target
        self.vx_m_s = vx_m_s
        self.vy_m_s = vy_m_s
        self.k_1_s = k_1_s

    def value(self, p: Vec4) -> tuple[float, ...]:
        return (p[3],)

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        return (E4,)

    def term(self, p: Vec4) -> TaskTerm:
        target = self.target
        rho = math.hypot(target.x_m - p[0], target.y_m - p[1])
        e = wrap_pi(bearing_rad(p[0], p[1], target) - p[3])
        fade = min(1.0, rho / MIN_RANGE_M)
        rate = bearing_rate_rad_s(p[0], p[1], self.vx_m_s, self.vy_m_s, target) * fade
        return TaskTerm(self.name, (E4,), (rate + self.k_1_s * fade * e,), (e,), 1.0, True)
