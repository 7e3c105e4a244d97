"""The composer: strict priority (property tests), where eq. (7) breaks it, damping, saturation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.control.composer import compose, saturate
from companion.control.params import Composition
from companion.control.tasks.base import TaskTerm
from companion.control.types import (
    Vec4,
)
from companion.motion import VelocityEnvelope

EPS = 0.1  # the default damping threshold
unit = st.floats(-1.0, 1.0)
rows = st.tuples(unit, unit, unit, unit).filter(lambda r: math.hypot(*r) > 0.05)
rates = st.floats(-5.0, 5.0)


@st.composite
def stacks(draw: st.DrawFn, max_tasks: int = 5) -> list[TaskTerm]:
    """Random priority-ordered stacks; some rows repeat (scaled) rows of higher tasks."""
    n_tasks = draw(st.integers(1, max_tasks))
    seen: list[Vec4] = []
    terms = []
    for k in range(n_tasks):
        dim = draw(st.integers(1, 3))
        jac = []
        for _ in range(dim):
            if seen and draw(st.booleans()) and draw(st.booleans()):
                base = draw(st.sampled_from(seen))
                scale = draw(st.floats(0.2, 3.0))
                row = (base[0] * scale, base[1] * scale, base[2] * scale, base[3] * scale)
            else:
                row = draw(rows)
            jac.append(row)
            seen.append(row)
        rate = tuple(draw(rates) for _ in range(dim))
        terms.append(TaskTerm(f"t{k}", tuple(jac), rate, rate))
    return terms


def total(contributions: list[list[float]]) -> np.ndarray:
    return np.sum(np.array(contributions, dtype=float).reshape(-1, 4), axis=0)


def undamped(pivots: list[tuple[float, ...]], upto: int) -> bool:
    """No row of tasks 0..upto has a pivot in the damped band (dependent rows are fine)."""
    return all(s >= EPS or s < 1e-9 for task in pivots[: upto + 1] for s in task)


@settings(max_examples=200, deadline=None)
@given(stacks())
def test_lower_tasks_never_change_a_higher_task_rate(terms: list[TaskTerm]) -> None:
    full = compose(terms)
    u = total(full.contributions)
    for h, term in enumerate(terms):
        if not undamped(full.pivots, h):
            break  # a damped row lets lower tasks leak in by design; checked up to there
        alone = total(compose(terms[: h + 1]).contributions)
        jac = np.array(term.jacobian)
        np.testing.assert_allclose(
            jac @ u, jac @ alone, atol=1e-9 * (1 + np.abs(jac @ alone).max())
        )


@settings(max_examples=100, deadline=None)
@given(stacks(max_tasks=1))
def test_a_single_task_gets_its_rate_when_it_can(terms: list[TaskTerm]) -> None:
    term = terms[0]
    jac = np.array(term.jacobian)
    assume(np.linalg.matrix_rank(jac, tol=1e-6) == jac.shape[0])
    composed = compose(terms)
    assume(all(s >= EPS for s in composed.pivots[0]))
    np.testing.assert_allclose(jac @ total(composed.contributions), term.rate, atol=1e-9)
    # and it is the minimum-norm solution: the pseudo-inverse's
    np.testing.assert_allclose(
        total(composed.contributions), np.linalg.pinv(jac) @ np.array(term.rate), atol=1e-9
    )


@settings(max_examples=100, deadline=None)
@given(stacks(max_tasks=2))
def test_the_paper_form_equals_strict_priority_for_two_tasks(terms: list[TaskTerm]) -> None:
    strict = total(compose(terms, Composition.STRICT).contributions)
    paper = total(compose(terms, Composition.PAPER_EQ7).contributions)
    # the first task's projector is the same in both; only its own pivots could differ
    np.testing.assert_allclose(strict, paper, atol=1e-9)


def three_tasks() -> list[TaskTerm]:
    """J1 = e_x, J2 = (e_x + e_y)/sqrt 2 (not orthogonal to J1), J3 = e_y."""
    s = math.sqrt(0.5)
    return [
        TaskTerm("t1", ((1.0, 0.0, 0.0, 0.0),), (1.0,), (0.0,)),
        TaskTerm("t2", ((s, s, 0.0, 0.0),), (2.0,), (0.0,)),
        TaskTerm("t3", ((0.0, 1.0, 0.0, 0.0),), (3.0,), (0.0,)),
    ]


def test_the_paper_form_breaks_strict_priority_with_three_tasks() -> None:
    terms = three_tasks()
    j2 = np.array(terms[1].jacobian[0])
    two = total(compose(terms[:2]).contributions)
    paper = total(compose(terms, Composition.PAPER_EQ7).contributions)
    strict = total(compose(terms, Composition.STRICT).contributions)
    # eq. (7): N1 N2 is not a projector onto null(J1) n null(J2): task 3 leaks into task 2
    assert abs(j2 @ paper - j2 @ two) > 0.5
    # the stacked projector keeps task 2's rate exactly; task 3 has no room left in x-y
    assert j2 @ strict == pytest.approx(j2 @ two, abs=1e-12)
    np.testing.assert_allclose(strict, two, atol=1e-12)
    # both keep task 1 (the product starts with N1)
    assert paper[0] == pytest.approx(two[0]) and strict[0] == pytest.approx(two[0])


def test_damping_fades_the_projector_as_rows_become_collinear() -> None:
    """Task 2's row turns onto task 1's: the room left for task 3 changes continuously."""
    previous = None
    for theta in np.linspace(0.0, 3 * EPS, 301):
        terms = [
            TaskTerm("t1", ((1.0, 0.0, 0.0, 0.0),), (0.0,), (0.0,)),
            TaskTerm("t2", ((math.cos(theta), math.sin(theta), 0.0, 0.0),), (0.0,), (0.0,)),
            TaskTerm("t3", ((0.0, 1.0, 0.0, 0.0),), (1.0,), (0.0,)),
        ]
        u = total(compose(terms).contributions)
        assert np.all(np.isfinite(u))
        if previous is not None:
            assert np.abs(u - previous).max() < 0.02  # no jump anywhere on the sweep
        previous = u
    # collinear: task 3 moves freely along y; well apart: task 2 owns y entirely
    first = total(
        compose(
            [
                *three_tasks()[:1],
                TaskTerm("t2", ((1.0, 0.0, 0.0, 0.0),), (0.0,), (0.0,)),
                TaskTerm("t3", ((0.0, 1.0, 0.0, 0.0),), (1.0,), (0.0,)),
            ]
        ).contributions
    )
    assert first[1] == pytest.approx(1.0)
    assert abs(previous[1]) < 1e-12


def test_a_task_with_nearly_dependent_rows_stays_bounded() -> None:
    """A 2-row task whose rows become parallel: the undamped pseudo-inverse grows as 1/theta."""
    norms = []
    for theta in (1e-1, 1e-2, 1e-4, 1e-8, 0.0):
        term = TaskTerm(
            "t",
            ((1.0, 0.0, 0.0, 0.0), (math.cos(theta), math.sin(theta), 0.0, 0.0)),
            (1.0, 2.0),
            (0, 0),
        )
        u = total(compose([term]).contributions)
        assert np.all(np.isfinite(u))
        norms.append(float(np.linalg.norm(u)))
    assert max(norms) < 20.0  # 1/eps scale, against 1e8 for the plain pseudo-inverse at 1e-8
    assert norms[-1] == pytest.approx(1.0)  # exactly parallel: the dependent row is dropped


def test_activation_scales_contribution_and_projector() -> None:
    lower = TaskTerm("low", ((1.0, 0.0, 0.0, 0.0),), (1.0,), (0.0,))
    for a in (0.0, 0.25, 0.5, 1.0):
        top = TaskTerm("top", ((1.0, 0.0, 0.0, 0.0),), (-2.0,), (0.0,), a)
        u = total(compose([top, lower]).contributions)
        assert u[0] == pytest.approx(-2.0 * a + (1.0 - a) * 1.0)


limits_st = st.builds(
    VelocityEnvelope,
    st.floats(0.5, 10.0),
    st.floats(0.5, 4.0),
    st.floats(0.5, 4.0),
    st.floats(0.2, 2.0),
)


@settings(max_examples=200, deadline=None)
@given(stacks(), limits_st, st.floats(1.0, 20.0))
def test_saturation_keeps_limits_and_priority(
    terms: list[TaskTerm], limits: VelocityEnvelope, gain: float
) -> None:
    terms = [t._replace(rate=tuple(gain * r for r in t.rate)) for t in terms]
    composed = compose(terms)
    u, scales = saturate(composed.contributions, limits)
    assert math.hypot(u[0], u[1]) <= limits.max_horizontal_m_s * (1 + 1e-12)
    assert -limits.max_down_m_s - 1e-12 <= u[2] <= limits.max_up_m_s + 1e-12
    assert abs(u[3]) <= limits.max_yaw_rate_rad_s + 1e-12
    assert all(0.0 <= s <= 1.0 for s in scales)
    scaled = [[s * c for c in d] for s, d in zip(scales, composed.contributions, strict=True)]
    for h, term in enumerate(terms):
        if not undamped(composed.pivots, h):
            break
        jac = np.array(term.jacobian)
        partial = total(scaled[: h + 1])
        # a lower task's scaled contribution still lies in the null space of the higher ones
        np.testing.assert_allclose(
            jac @ np.array(u), jac @ partial, atol=1e-8 * (1 + np.abs(jac @ partial).max())
        )


def test_saturation_scales_the_lowest_tasks_first() -> None:
    limits = VelocityEnvelope(max_horizontal_m_s=5.0, max_yaw_rate_rad_s=1.0)
    contributions = [[3.0, 0.0, 0.0, 0.0], [0.0, 6.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.5]]
    u, scales = saturate(contributions, limits)
    assert scales[0] == 1.0
    assert scales[1] == pytest.approx(4.0 / 6.0)  # fills the disk: 3^2 + 4^2 = 5^2
    assert scales[2] == 1.0  # yaw rate has its own limit, untouched
    assert u == pytest.approx((3.0, 4.0, 0.0, 0.5))


def test_saturation_of_the_top_task_keeps_its_direction_and_drops_the_rest() -> None:
    limits = VelocityEnvelope(max_horizontal_m_s=5.0)
    u, scales = saturate([[6.0, 8.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]], limits)
    assert u == pytest.approx((3.0, 4.0, 0.0, 0.0))
    assert scales == pytest.approx([0.5, 0.0])
