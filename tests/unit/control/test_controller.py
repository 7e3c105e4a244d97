"""The controller as a function of one snapshot: faults, limits, singular configurations, the
supervisor's stack and hysteresis."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.control import (
    Composition,
    ControlConfigError,
    Controller,
    ControllerParams,
    ControlMode,
    Geofence,
    Neighbour,
    Objective,
    OwnState,
    Reference,
    RingSpec,
    Snapshot,
    Target,
    orbit_reference,
)
from companion.motion import ZERO_VELOCITY, VelocityEnvelope

TARGET = Target(26.4166, 72.2725, 0.0)
LIMITS = VelocityEnvelope()


def snap(
    own: OwnState,
    objective: Objective | None = None,
    neighbours: tuple[Neighbour, ...] = (),
    fence: Geofence | None = None,
    drone_id: int = 1,
    t_s: float = 0.0,
) -> Snapshot:
    objective = objective or Objective.hold(own.x_m, own.y_m, own.z_m)
    return Snapshot(t_s, drone_id, own, objective, neighbours, fence, LIMITS)


def within_limits(u: tuple[float, float, float, float], limits: VelocityEnvelope = LIMITS) -> bool:
    return (
        all(math.isfinite(c) for c in u)
        and math.hypot(u[0], u[1]) <= limits.max_horizontal_m_s + 1e-9
        and -limits.max_down_m_s - 1e-9 <= u[2] <= limits.max_up_m_s + 1e-9
        and abs(u[3]) <= limits.max_yaw_rate_rad_s + 1e-9
    )


@pytest.mark.parametrize(
    "bad",
    [
        dict(own=OwnState(math.nan, 0.0, 20.0, 0.0)),
        dict(own=OwnState(0.0, 0.0, 20.0, math.inf)),
        dict(own=OwnState(0.0, 0.0, 20.0, 0.0, vx_m_s=math.nan)),
        dict(own=OwnState(0.0, 0.0, 20.0, 0.0), neighbours=(Neighbour(2, 3.0, math.nan, 20.0),)),
        dict(
            own=OwnState(0.0, 0.0, 20.0, 0.0), neighbours=(Neighbour(2, 3.0, 0.0, 20.0, math.inf),)
        ),
        dict(
            own=OwnState(0.0, 0.0, 20.0, 0.0),
            objective=Objective.track(Reference(math.nan, 0.0, 20.0)),
        ),
        dict(
            own=OwnState(0.0, 0.0, 20.0, 0.0),
            objective=Objective.track(Reference(0.0, 0.0, 20.0, yaw_rad=math.inf)),
        ),
        dict(own=OwnState(0.0, 0.0, 20.0, 0.0), t_s=math.nan),
    ],
)
def test_non_finite_input_gives_zero_command_and_a_counted_fault(bad: dict) -> None:
    ctl = Controller()
    for expected_count in (1, 2):
        out = ctl.step(snap(**bad))
        assert out.command == ZERO_VELOCITY
        assert out.diagnostics.faults and out.diagnostics.faults[0].startswith("non-finite input")
        assert out.diagnostics.fault_count == expected_count == ctl.fault_count
    # a good tick afterwards works and keeps the count
    good = ctl.step(snap(OwnState(0.0, 0.0, 20.0, 0.0), Objective.hold(5.0, 0.0, 20.0)))
    assert (
        good.command.vx_m_s > 0.0
        and good.diagnostics.fault_count == 2
        and not good.diagnostics.faults
    )


def test_an_internal_error_gives_zero_command_and_a_fault(monkeypatch: pytest.MonkeyPatch) -> None:
    import companion.control.controller as controller_module

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(controller_module, "compose", broken)
    out = Controller().step(snap(OwnState(0.0, 0.0, 20.0, 0.0), Objective.hold(5.0, 0.0, 20.0)))
    assert out.command == ZERO_VELOCITY
    assert "boom" in out.diagnostics.faults[0] and out.diagnostics.fault_count == 1


finite = st.floats(-200.0, 200.0)
own_st = st.builds(
    OwnState, finite, finite, st.floats(0.0, 80.0), st.floats(-4.0, 4.0), finite, finite, finite
)
neighbour_st = st.builds(
    Neighbour,
    st.integers(2, 50),
    st.floats(-30.0, 30.0),
    st.floats(-30.0, 30.0),
    st.floats(10.0, 30.0),
    st.floats(-10.0, 10.0),
    st.floats(-10.0, 10.0),
    st.floats(-3.0, 3.0),
)


@st.composite
def objectives(draw: st.DrawFn) -> Objective:
    mode = draw(st.sampled_from(ControlMode))
    ref = Reference(
        draw(finite),
        draw(finite),
        draw(st.floats(0.0, 60.0)),
        draw(finite),
        draw(finite),
        draw(st.floats(-5.0, 5.0)),
        draw(st.none() | st.floats(-4.0, 4.0)),
    )
    if mode is ControlMode.RING:
        return Objective.ring_around(
            TARGET, RingSpec(draw(st.floats(1.0, 40.0)), 20.0, draw(st.floats(-1.0, 1.0)))
        )
    if mode is ControlMode.ORBIT:
        return Objective.orbit(ref, TARGET)
    if mode is ControlMode.GOTO:
        return Objective.goto(
            ref.x_m, ref.y_m, ref.z_m, draw(st.none() | st.floats(0.5, 20.0)), ref.yaw_rad
        )
    if mode is ControlMode.HOLD:
        return Objective.hold(ref.x_m, ref.y_m, ref.z_m, ref.yaw_rad)
    return Objective.track(ref)


FENCE = Geofence.build(
    keep_in=((-100.0, -100.0), (100.0, -100.0), (100.0, 100.0), (-100.0, 100.0)),
    z_min_m=5.0,
    z_max_m=60.0,
    no_fly=[((10.0, 10.0), (20.0, 10.0), (20.0, 20.0), (10.0, 20.0))],
)


@settings(max_examples=200, deadline=None)
@given(
    own_st,
    objectives(),
    st.lists(neighbour_st, max_size=6),
    st.booleans(),
    st.sampled_from(Composition),
)
def test_any_snapshot_gives_a_finite_command_within_limits(
    own: OwnState,
    objective: Objective,
    neighbours: list[Neighbour],
    fenced: bool,
    composition: Composition,
) -> None:
    # neighbours placed around the drone, some of them on top of it or of each other
    placed = tuple(
        Neighbour(n.drone_id, own.x_m + n.x_m, own.y_m + n.y_m, n.z_m, n.vx_m_s, n.vy_m_s, n.vz_m_s)
        for n in neighbours
    )
    ctl = Controller(ControllerParams(composition=composition))
    out = ctl.step(snap(own, objective, placed, FENCE if fenced else None))
    assert not out.diagnostics.faults, out.diagnostics.faults
    assert within_limits(out.command.as_tuple())
    assert [t.name for t in out.diagnostics.tasks][-1] in ("yaw", "camera")


def test_singular_configurations_give_finite_commands() -> None:
    at_goal = OwnState(10.0, 20.0, 20.0, 0.5)
    ctl = Controller()
    for objective in (
        Objective.track(Reference(10.0, 20.0, 20.0)),
        Objective.goto(10.0, 20.0, 20.0),
        Objective.hold(10.0, 20.0, 20.0),
    ):
        out = ctl.step(snap(at_goal, objective))
        assert out.command.as_tuple() == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-12)
    # directly above the target, in ORBIT and RING: bearing and ring direction undefined
    above = OwnState(TARGET.x_m, TARGET.y_m, 20.0, 1.0, 0.5, -0.5, 0.0)
    for objective in (
        Objective.orbit(
            orbit_reference(TARGET.x_m, TARGET.y_m, 20.0, 15.0, math.radians(5), 0.0), TARGET
        ),
        Objective.ring_around(TARGET, RingSpec(10.0, 20.0)),
    ):
        out = ctl.step(snap(above, objective))
        assert within_limits(out.command.as_tuple()) and not out.diagnostics.faults
        assert out.gimbal_pitch_rad == pytest.approx(-math.pi / 2)


def test_coincident_drones_split_in_opposite_directions() -> None:
    here = OwnState(5.0, 5.0, 20.0, 0.0)
    a = Controller().step(snap(here, neighbours=(Neighbour(2, 5.0, 5.0, 20.0),), drone_id=1))
    b = Controller().step(snap(here, neighbours=(Neighbour(1, 5.0, 5.0, 20.0),), drone_id=2))
    ua, ub = a.command.as_tuple(), b.command.as_tuple()
    assert within_limits(ua) and within_limits(ub)
    speed = math.hypot(ua[0], ua[1])
    assert speed > 1.0
    # opposite radial pushes (the sideways yield terms are opposite too: each keeps the other left)
    assert (ua[0] * ub[0] + ua[1] * ub[1]) / (speed * math.hypot(ub[0], ub[1])) < -0.99


def test_collinear_neighbours_give_a_finite_bounded_command() -> None:
    """The middle drone of three on a line: two opposite, dependent collision rows.

    Strict priority: the closest neighbour's task wins (the second row is dependent and gets
    nothing); the push is away from the closest, bounded by the limits, finite at every offset.
    """
    middle = OwnState(0.0, 0.0, 20.0, 0.0)
    for offset in (0.0, 1e-9, 1e-4, 1e-2):
        neighbours = (Neighbour(2, -6.0, offset, 20.0), Neighbour(3, 6.5, -offset, 20.0))
        out = Controller().step(snap(middle, Objective.hold(0.0, 0.0, 20.0), neighbours))
        u = out.command.as_tuple()
        assert within_limits(u)
        assert u[0] > 0.0  # away from the closest (at x = -6)
        assert out.diagnostics.collision_ids == (2, 3)
        assert out.diagnostics.tasks[1].name == "collision:3"
    tie = (Neighbour(2, -6.0, 0.0, 20.0), Neighbour(3, 6.0, 0.0, 20.0))
    assert within_limits(Controller().step(snap(middle, neighbours=tie)).command.as_tuple())


def command_at(distance_m: float, engaged: Controller | None = None) -> tuple[float, ...]:
    ctl = engaged or Controller()
    own = OwnState(0.0, 0.0, 20.0, 0.0)
    out = ctl.step(
        snap(
            own,
            Objective.track(Reference(0.0, 0.0, 20.0, 4.0, 0.0, 0.0)),
            (Neighbour(2, distance_m, 0.0, 20.0, -3.0),),
        )
    )
    return out.command.as_tuple()


def test_the_command_is_continuous_at_the_activation_distance() -> None:
    sigma = ControllerParams().sigma_ca_m
    outside, inside = command_at(sigma + 1e-7), command_at(sigma - 1e-7)
    assert max(abs(a - b) for a, b in zip(outside, inside, strict=True)) < 1e-5
    # and it pushes harder the closer the neighbour is
    pushes = [-command_at(d)[0] for d in (9.5, 8.0, 6.0, 4.0)]
    assert pushes == sorted(pushes) and pushes[0] < pushes[-1]


def test_hysteresis_and_order() -> None:
    ctl = Controller()
    own = OwnState(0.0, 0.0, 20.0, 0.0)

    def ids(*neighbours: Neighbour) -> tuple[int, ...]:
        return ctl.step(snap(own, neighbours=neighbours)).diagnostics.collision_ids

    assert ids(Neighbour(2, 10.5, 0.0, 20.0)) == ()  # not yet engaged
    assert ids(Neighbour(2, 9.9, 0.0, 20.0)) == (2,)
    assert ids(Neighbour(2, 10.8, 0.0, 20.0)) == (2,)  # within the release band: kept
    assert ids(Neighbour(2, 11.2, 0.0, 20.0)) == ()  # released
    closest_first = ids(
        Neighbour(5, 0.0, 8.0, 20.0), Neighbour(3, 4.0, 0.0, 20.0), Neighbour(4, 0.0, -6.0, 20.0)
    )
    assert closest_first == (3, 4, 5)
    tasks = ctl.step(snap(own, neighbours=(Neighbour(3, 4.0, 0.0, 20.0),))).diagnostics.tasks
    assert [t.name for t in tasks] == ["collision:3", "yield", "position", "yaw"]


def test_our_own_echo_is_not_a_neighbour() -> None:
    own = OwnState(0.0, 0.0, 20.0, 0.0)
    out = Controller().step(snap(own, neighbours=(Neighbour(1, 0.0, 0.0, 20.0),), drone_id=1))
    assert out.diagnostics.collision_ids == ()
    assert out.command.as_tuple() == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-12)


def test_far_neighbours_cost_one_distance_each_and_add_no_task() -> None:
    own = OwnState(0.0, 0.0, 20.0, 0.0)
    far = tuple(Neighbour(i, 100.0 + i, 50.0, 20.0) for i in range(2, 1000))
    out = Controller().step(snap(own, neighbours=far))
    assert out.diagnostics.collision_ids == () and len(out.diagnostics.tasks) == 2


def test_fence_is_above_collision_avoidance_in_the_stack() -> None:
    own = OwnState(98.0, 0.0, 20.0, 0.0)
    out = Controller().step(snap(own, neighbours=(Neighbour(2, 93.0, 0.0, 20.0),), fence=FENCE))
    names = [t.name for t in out.diagnostics.tasks]
    assert names[0].startswith("keep_in") and names.index("collision:2") > 0
    assert out.command.vx_m_s <= 1e-9  # pushed by the neighbour towards the fence, but not across


def test_fence_below_collision_avoidance_on_request() -> None:
    own = OwnState(98.0, 0.0, 20.0, 0.0)
    params = ControllerParams(fence_above_collision=False)
    out = Controller(params).step(
        snap(own, neighbours=(Neighbour(2, 93.0, 0.0, 20.0),), fence=FENCE)
    )
    names = [t.name for t in out.diagnostics.tasks]
    assert names[:2] == ["collision:2", "yield"] and names[2].startswith("keep_in")


def test_the_command_is_continuous_where_the_fence_activates() -> None:
    margin = ControllerParams().fence_margin_m

    def command(x_m: float) -> tuple[float, ...]:
        """A drone on its reference, which runs east (out of the square) at 3 m/s."""
        own = OwnState(x_m, 0.0, 20.0, 0.0)
        objective = Objective.track(Reference(x_m, 0.0, 20.0, 3.0, 1.0, 0.0))
        return Controller().step(snap(own, objective, fence=FENCE)).command.as_tuple()

    edge = 100.0 - margin
    before, after = command(edge - 1e-7), command(edge + 1e-7)
    assert max(abs(a - b) for a, b in zip(before, after, strict=True)) < 1e-5
    # deeper in the margin the outward motion is taken away, then reversed
    assert command(100.0 - 0.5 * margin)[0] <= 1e-9 < command(edge - 1.0)[0]


def test_modes_put_the_camera_on_the_target() -> None:
    own = OwnState(TARGET.x_m + 15.0, TARGET.y_m, 20.0, 0.5)
    ref = orbit_reference(TARGET.x_m, TARGET.y_m, 20.0, 15.0, math.radians(5.0), 0.0)
    out = Controller().step(snap(own, Objective.orbit(ref, TARGET)))
    assert [t.name for t in out.diagnostics.tasks] == ["position", "camera"]
    assert out.command.omega_rad_s > 0.0  # yaw from 0.5 rad CCW towards pi (west, the target)
    assert out.gimbal_pitch_rad == pytest.approx(math.atan2(-20.0, 15.0))
    out = Controller().step(snap(own, Objective.ring_around(TARGET, RingSpec(10.0, 20.0))))
    assert [t.name for t in out.diagnostics.tasks] == ["ring_shape", "ring_spacing", "camera"]
    assert out.command.vx_m_s < 0.0  # in to the 10 m ring


def test_configuration_is_validated() -> None:
    with pytest.raises(ControlConfigError):
        ControllerParams(sigma_ca_m=-1.0)
    with pytest.raises(ControlConfigError):
        ControllerParams(neighbour_radius_m=5.0)
    with pytest.raises(ValueError, match="max_horizontal_m_s"):
        VelocityEnvelope(max_horizontal_m_s=0.0)
    with pytest.raises(ControlConfigError):
        RingSpec(0.0, 20.0)
    with pytest.raises(ControlConfigError):
        Objective(ControlMode.ORBIT, reference=Reference(0.0, 0.0, 0.0))
    with pytest.raises(ControlConfigError):
        Objective(ControlMode.TRACK)
