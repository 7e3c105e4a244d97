"""The task shape (after pink's `Task`): dimension, value sigma(p), Jacobian, desired task rate.

A task of dimension m maps the pose p = [x, y, z, psi] (mission ENU, m and rad) to sigma(p) in
R^m; its Jacobian J = d sigma / d p is m x 4, so that sigma_dot = J u for u = [vx, vy, vz, omega].
Each tick it yields a `TaskTerm`: J, the desired task rate v = sigma_dot_d + Lambda (sigma_d -
sigma) (the standard NSB form), the error sigma_d - sigma for the diagnostics, and a smooth
activation in [0, 1] (set-based tasks such as collision avoidance and the fence fade in near
their threshold; always-on tasks have 1).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from companion.control.types import Vec4


class TaskTerm(NamedTuple):
    """One task's contribution request for this tick (what the composer consumes)."""

    name: str
    jacobian: tuple[Vec4, ...]
    rate: tuple[float, ...]
    error: tuple[float, ...]
    activation: float = 1.0
    orthonormal: bool = False
    """The task vouches that its rows are unit vectors, mutually orthogonal (the composer then
    skips normalizing and orthogonalizing them within the task)."""


class Task(Protocol):
    """What every task provides; `value` and `jacobian` exist so tests can check J numerically."""

    name: str
    dim: int

    def value(self, p: Vec4) -> tuple[float, ...]:
        """sigma(p), the task variable at pose p."""
        ...

    def jacobian(self, p: Vec4) -> tuple[Vec4, ...]:
        """d sigma / d p at pose p: `dim` rows of 4."""
        ...

    def term(self, p: Vec4) -> TaskTerm:
        """The Jacobian, desired rate, error and activation at pose p."""
        ...


E1: Vec4 = (1.0, 0.0, 0.0, 0.0)
E2: Vec4 = (0.0, 1.0, 0.0, 0.0)
E3: Vec4 = (0.0, 0.0, 1.0, 0.0)
E4: Vec4 = (0.0, 0.0, 0.0, 1.0)


def smoothstep(x: float) -> float:
    """0 for x <= 0, 1 for x >= 1, 3x^2 - 2x^3 in between (C1: no jump in value or slope)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


GOLDEN_ANGLE_RAD = 2.399963229728653


def tie_break_direction_rad(id_a: int, id_b: int) -> float:
    """A deterministic horizontal direction for an undefined geometry (coincident points).

    Depends only on the unordered pair, so two drones computing it agree; the caller flips the
    sign for one of them.
    """
    lo, hi = (id_a, id_b) if id_a <= id_b else (id_b, id_a)
    return ((lo * 7919 + hi) * GOLDEN_ANGLE_RAD) % 6.283185307179586
