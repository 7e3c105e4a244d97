"""Set-based tasks blended in, not switched: the fence's velocity barrier (continuous command
across its activation, no chatter against a lagging vehicle at the boundary, strict priority
once active)."""

from __future__ import annotations

import itertools
import math

from companion.control import (
    Controller,
    ControllerParams,
    Geofence,
    Neighbour,
    Objective,
    OwnState,
    Reference,
    Snapshot,
)
from companion.motion import VelocityEnvelope

FENCE = Geofence.build(keep_in=((-500.0, -100.0), (500.0, -100.0), (500.0, 100.0), (-500.0, 100.0)))
LIMITS = VelocityEnvelope()
PARAMS = ControllerParams()
STOP_M = 100.0 - 0.5 * PARAMS.fence_margin_m  # where the barrier brings an approach to rest


def _step(ctl: Controller, own: OwnState, ref: Reference,
          neighbours: tuple[Neighbour, ...] = ()) -> tuple[float, ...]:
    snap = Snapshot(0.0, 1, own, Objective.track(ref), neighbours, FENCE, LIMITS)
    return ctl.step(snap).command.as_tuple()


def test_the_command_is_lipschitz_across_the_whole_activation() -> None:
    """A drone whose reference runs north-east out of the area at 5 m/s, swept through the
    band where the barrier takes over: no jump anywhere, slope of the order of k_fence."""
    ctl = Controller()
    step_m = 0.002
    ys = [90.0 + i * step_m for i in range(int(11.0 / step_m))]
    vy = [_step(ctl, OwnState(0.0, y, 20.0, 0.0), Reference(0.0, y, 20.0, 3.0, 4.0, 0.0))[1]
          for y in ys]
    slopes = [abs(b - a) / step_m for a, b in itertools.pairwise(vy)]
    assert max(slopes) < 3.0 * PARAMS.k_fence_1_s
    assert vy[0] > 3.9 and vy[-1] < 0.0  # free far inside, sent back beyond d_stop


def test_no_chatter_against_a_lagging_vehicle_along_the_boundary() -> None:
    """The reference runs east 3 m outside the north edge; the vehicle follows the command
    through a 0.8 s first-order lag after 0.1 s of dead time (slower than ArduCopter's
    GUIDED response): the drone slides along the edge without crossing it or oscillating."""
    dt_s, tau_s, delay = 0.05, 0.8, 2
    ctl = Controller()
    x, y, vx, vy = 0.0, 80.0, 0.0, 0.0
    queue = [(0.0, 0.0)] * delay
    ys: list[float] = []
    for i in range(int(60.0 / dt_s)):
        t = i * dt_s
        ref = Reference(5.0 * t, 103.0, 20.0, 5.0, 0.0, 0.0)
        u = _step(ctl, OwnState(x, y, 20.0, 0.0, vx, vy, 0.0), ref)
        queue.append((u[0], u[1]))
        ux, uy = queue.pop(0)
        vx += (ux - vx) * dt_s / tau_s
        vy += (uy - vy) * dt_s / tau_s
        x += vx * dt_s
        y += vy * dt_s
        ys.append(y)
    assert max(ys) < 100.0
    late = ys[int(30.0 / dt_s):]
    assert max(late) - min(late) < 0.05
    assert abs(late[-1] - STOP_M) < 0.3


def test_an_active_barrier_keeps_its_rate_against_every_task_below() -> None:
    """At the stop distance the barrier allows d_dot = 0: a neighbour pushing the drone out
    and a reference outside do not change the distance rate (strict priority)."""
    ctl = Controller()
    own = OwnState(0.0, STOP_M, 20.0, 0.0)
    pushing = (Neighbour(2, 0.0, STOP_M - 6.0, 20.0, 0.0, 2.0, 0.0),)
    u = _step(ctl, own, Reference(10.0, 110.0, 20.0, 2.0, 5.0, 0.0), pushing)
    assert abs(u[1]) < 1e-9
    assert abs(u[0]) > 1.0  # the null space (east-west) still serves the tasks below (yield)
    names = [t.name for t in ctl.step(Snapshot(0.0, 1, own, Objective.track(
        Reference(10.0, 110.0, 20.0, 2.0, 5.0, 0.0)), pushing, FENCE, LIMITS)).diagnostics.tasks]
    assert names[0].startswith("keep_in") and "collision:2" in names


def test_the_barrier_is_off_while_the_command_respects_it() -> None:
    ctl = Controller()
    own = OwnState(0.0, 96.0, 20.0, 0.0)  # inside the old margin, moving along the edge
    snap = Snapshot(0.0, 1, own, Objective.track(Reference(0.0, 96.0, 20.0, 5.0, 0.0, 0.0)),
                    (), FENCE, LIMITS)
    out = ctl.step(snap)
    assert all(t.activation == 0.0 for t in out.diagnostics.tasks if t.name.startswith("keep"))
    assert math.isclose(out.command.vx_m_s, 5.0, abs_tol=1e-9)


def test_back_and_forth_across_the_activation_gives_the_same_command() -> None:
    """The state moving back and forth across the band where the barrier takes over: the
    command is a function of the state alone (no memory, so no hysteresis loop to chatter
    around), continuous at every crossing."""
    ctl = Controller()
    # the barrier blends in where r_min - J u_0 = 4 - (97.5 - y) goes from 0 to the 0.5 m/s band
    band_m = [92.5 + 0.01 * i for i in range(300)]  # y = 93.5 to 94 m inside
    sweep = band_m + band_m[::-1] + band_m

    def vy(y_m: float) -> float:
        own = OwnState(0.0, y_m, 20.0, 0.0)
        return _step(ctl, own, Reference(0.0, y_m, 20.0, 3.0, 4.0, 0.0))[1]

    commands = [vy(y) for y in sweep]
    n = len(band_m)
    assert commands[:n] == commands[n: 2 * n][::-1] == commands[2 * n:]
    assert max(abs(b - a) for a, b in itertools.pairwise(commands)) < 3.0 * 0.01
