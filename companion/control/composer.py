"""Null-space composition of a priority-ordered task list, and saturation that keeps the order.

NSB (Antonelli, Arrichiello, Chiaverini 2008): u = sum_k N_(1..k-1) a_k J_k^+ v_k, where
N_(1..k-1) = I - J_A^+ J_A is the projector onto the null space of the stacked Jacobians
J_A = [J_1; ...; J_(k-1)] of all higher tasks, so a lower task never changes a higher task's rate.
The paper's eq. (7) replaces N_(1..k-1) by the product N_1 N_2 ... N_(k-1) of each task's own
projector; that is strict priority only for two tasks (for three, task 3 leaks into task 2
whenever J_1 and J_2 are not orthogonal). It is kept as `Composition.PAPER_EQ7` to show that.

How it is computed (4-vectors in plain floats: faster than numpy calls at this size):
- Each Jacobian row is normalized (J_i / |J_i|, rate v_i / |J_i|): damping is then independent
  of the task's units (the ring's tangential row is 1/rho, a few hundredths of a metre^-1).
- J_A^+ J_A is kept as an orthonormal basis of the stacked rows (Gram-Schmidt); a row whose
  residual against the rows above has norm s (1 when orthogonal, 0 when dependent) enters the
  projector with weight s^2 / (s^2 + lambda^2), lambda^2 = eps^2 (1 - (s/eps)^2) for s < eps and 0
  above (variable damping, Chiaverini 1997): the weight is min(1, (s/eps)^2), so the projector
  fades continuously instead of jumping when rows become dependent (collinear neighbours).
- J_k^+ v_k is the task's own minimum-norm solution, with the same damping on its own pivots.
- A task's activation a in [0, 1] scales both its contribution and its projector weight: a
  set-based task fades in and out without a jump in u.
With every pivot >= eps and every activation 1 this is the exact NSB solution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from companion.control.params import Composition
from companion.control.tasks.base import TaskTerm
from companion.control.types import Vec4
from companion.motion import VelocityEnu, VelocityEnvelope

ZERO_ROW_NORM = 1e-12
DEPENDENT_PIVOT = 1e-9


class Composed(NamedTuple):
    """Per task (in priority order): its contribution to u, and the pivots of its rows.

    A pivot is the norm of a normalized row's residual against the rows above it (in the stack
    for STRICT, within the task for PAPER_EQ7's own projector): 1 = independent, 0 = dependent,
    in between = damped if below the damping threshold. Zero rows are left out.
    """

    contributions: list[list[float]]
    pivots: list[tuple[float, ...]]


def _weight(s: float, eps: float) -> float:
    """Damped projector weight of a pivot: s^2 / (s^2 + lambda(s)^2) = min(1, (s/eps)^2)."""
    return 1.0 if s >= eps else (s * s) / (eps * eps)


def _damped_inverse(s: float, eps: float) -> float:
    """s / (s^2 + lambda(s)^2): 1/s above eps, s/eps^2 below (continuous at eps, 0 at 0)."""
    return 1.0 / s if s >= eps else s / (eps * eps)


def _own_solution(
    rows: list[list[float]], rates: list[float], eps: float
) -> tuple[list[float], list[tuple[list[float], float]]]:
    """The task's damped minimum-norm x with rows . x = rates, and its own orthonormal basis.

    Gram-Schmidt of the rows gives J^T = Q R; x = Q y with R^T y = rates (forward substitution,
    each division damped). Returns x and [(q_i, pivot_i)].
    """
    if len(rows) == 1:  # the common case: one unit row
        r = rows[0]
        v = rates[0]
        return [r[0] * v, r[1] * v, r[2] * v, r[3] * v], [(r, 1.0)]
    basis: list[tuple[list[float], float]] = []
    coeffs: list[float] = []
    x = [0.0, 0.0, 0.0, 0.0]
    for row, rate in zip(rows, rates, strict=True):
        res = list(row)
        rhs = rate
        for (q, _), y in zip(basis, coeffs, strict=True):
            c = q[0] * row[0] + q[1] * row[1] + q[2] * row[2] + q[3] * row[3]
            res[0] -= c * q[0]
            res[1] -= c * q[1]
            res[2] -= c * q[2]
            res[3] -= c * q[3]
            rhs -= c * y
        s = math.sqrt(res[0] * res[0] + res[1] * res[1] + res[2] * res[2] + res[3] * res[3])
        if s <= DEPENDENT_PIVOT:
            continue
        q = [res[0] / s, res[1] / s, res[2] / s, res[3] / s]
        y = rhs * _damped_inverse(s, eps)
        basis.append((q, s))
        coeffs.append(y)
        x[0] += q[0] * y
        x[1] += q[1] * y
        x[2] += q[2] * y
        x[3] += q[3] * y
    return x, basis


def _project(x: list[float], basis: Sequence[tuple[list[float], float]]) -> list[float]:
    """(I - sum_b w_b b b^T) x."""
    x0, x1, x2, x3 = x
    for b, w in basis:
        c = w * (b[0] * x0 + b[1] * x1 + b[2] * x2 + b[3] * x3)
        x0 -= c * b[0]
        x1 -= c * b[1]
        x2 -= c * b[2]
        x3 -= c * b[3]
    return [x0, x1, x2, x3]


def _normalized(term: TaskTerm) -> tuple[list[list[float]], list[float]]:
    rows: list[list[float]] = []
    rates: list[float] = []
    for row, rate in zip(term.jacobian, term.rate, strict=True):
        n = math.sqrt(row[0] * row[0] + row[1] * row[1] + row[2] * row[2] + row[3] * row[3])
        if n > ZERO_ROW_NORM:
            rows.append([row[0] / n, row[1] / n, row[2] / n, row[3] / n])
            rates.append(rate / n)
    return rows, rates


def compose(
    terms: Sequence[TaskTerm],
    composition: Composition = Composition.STRICT,
    damping_threshold: float = 0.1,
) -> Composed:
    """Each task's contribution to u (highest priority first); u is their sum."""
    eps = damping_threshold
    strict = composition is Composition.STRICT
    contributions: list[list[float]] = []
    pivots: list[tuple[float, ...]] = []
    stacked: list[tuple[list[float], float]] = []  # STRICT: basis of all rows so far
    full_rank = 0  # how many stacked directions have weight 1: at 4 nothing is left below
    own_projectors: list[list[tuple[list[float], float]]] = []  # PAPER_EQ7: one per task
    for term in terms:
        a = term.activation
        if a <= 0.0 or (strict and full_rank == 4):
            contributions.append([0.0, 0.0, 0.0, 0.0])
            pivots.append(())
            continue
        if term.orthonormal:  # the task vouches for unit, mutually orthogonal rows
            rows = [list(row) for row in term.jacobian]
            x = [0.0, 0.0, 0.0, 0.0]
            for row, rate in zip(rows, term.rate, strict=True):
                x[0] += row[0] * rate
                x[1] += row[1] * rate
                x[2] += row[2] * rate
                x[3] += row[3] * rate
            own = [(row, 1.0) for row in rows]
        else:
            rows, rates = _normalized(term)
            if not rows:
                contributions.append([0.0, 0.0, 0.0, 0.0])
                pivots.append(())
                continue
            x, own = _own_solution(rows, rates, eps)
        task_pivots: list[float] = []
        if strict:
            delta = _project(x, stacked)
            for row in rows:
                r0, r1, r2, r3 = row
                for b, _ in stacked:  # modified Gram-Schmidt
                    c = b[0] * r0 + b[1] * r1 + b[2] * r2 + b[3] * r3
                    r0 -= c * b[0]
                    r1 -= c * b[1]
                    r2 -= c * b[2]
                    r3 -= c * b[3]
                piv = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
                task_pivots.append(piv)
                if piv > DEPENDENT_PIVOT:
                    w = a * _weight(piv, eps)
                    stacked.append(([r0 / piv, r1 / piv, r2 / piv, r3 / piv], w))
                    if w == 1.0:
                        full_rank += 1
        else:
            delta = x
            for projector in reversed(own_projectors):  # N_1 N_2 ... N_(k-1) x
                delta = _project(delta, projector)
            own_projectors.append([(q, a * _weight(piv, eps)) for q, piv in own])
            task_pivots = [piv for _, piv in own]
        contributions.append([a * delta[0], a * delta[1], a * delta[2], a * delta[3]])
        pivots.append(tuple(task_pivots))
    return Composed(contributions, pivots)


def _max_step(u: list[float], d: list[float], envelope: VelocityEnvelope) -> float:
    """Largest alpha in [0, 1] with u + alpha d within the envelope (u itself is within it)."""
    alpha = 1.0
    # horizontal speed: |u_xy + alpha d_xy| <= V
    a2 = d[0] * d[0] + d[1] * d[1]
    if a2 > 0.0:
        v = envelope.max_horizontal_m_s
        b = u[0] * d[0] + u[1] * d[1]
        c = u[0] * u[0] + u[1] * u[1] - v * v
        if c > 0.0:
            c = 0.0
        disc = b * b - a2 * c
        alpha = min(alpha, (-b + math.sqrt(disc)) / a2)
    if d[2] > 0.0:
        alpha = min(alpha, (envelope.max_up_m_s - u[2]) / d[2])
    elif d[2] < 0.0:
        alpha = min(alpha, (-envelope.max_down_m_s - u[2]) / d[2])
    if d[3] > 0.0:
        alpha = min(alpha, (envelope.max_yaw_rate_rad_s - u[3]) / d[3])
    elif d[3] < 0.0:
        alpha = min(alpha, (-envelope.max_yaw_rate_rad_s - u[3]) / d[3])
    return max(0.0, alpha)


def saturate(
    contributions: Sequence[Sequence[float]], envelope: VelocityEnvelope
) -> tuple[Vec4, list[float]]:
    """Sum the contributions highest first, each scaled by the largest factor in [0, 1] that keeps
    the running sum within the envelope: the lowest tasks are scaled first, a higher task is scaled
    only if it alone would break a limit, and each contribution keeps its direction (so a lower
    task still acts only in the null space of the ones above). Returns u and the scale factors.
    The result lies inside the envelope (`VelocityEnvelope.clamp` guards against rounding).
    """
    u = [0.0, 0.0, 0.0, 0.0]
    scales: list[float] = []
    for d in contributions:
        alpha = _max_step(u, list(d), envelope)
        if alpha > 0.0:
            u[0] += alpha * d[0]
            u[1] += alpha * d[1]
            u[2] += alpha * d[2]
            u[3] += alpha * d[3]
        scales.append(alpha)
    if not all(math.isfinite(v) for v in u):
        return (u[0], u[1], u[2], u[3]), scales  # the caller turns this into a fault
    return envelope.clamp(VelocityEnu(u[0], u[1], u[2], u[3])).as_tuple(), scales
