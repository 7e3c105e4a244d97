"""The controller: snapshot in, bounded finite velocity command and diagnostics out.

`control_step(snapshot, params, state)` is a pure function; `Controller` wraps it and keeps the
one piece of memory the supervisor needs between ticks (which neighbours are engaged, for the
hysteresis) and the fault counter. The control loop never dies here: a non-finite input, or any
exception while computing, gives the zero command (hover in place) and a counted fault.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from companion.control.composer import compose, saturate
from companion.control.params import ControllerParams
from companion.control.supervisor import NonFiniteInput, build_stack
from companion.control.tasks.base import TaskTerm
from companion.control.tasks.geofence import barrier_activation
from companion.control.types import (
    ControlMode,
    ControlOutput,
    Diagnostics,
    Snapshot,
    TaskReport,
    Vec4,
)
from companion.motion import ZERO_VELOCITY, VelocityEnu

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class ControllerState:
    """What the controller carries from one tick to the next."""

    engaged_ids: frozenset[int] = frozenset()
    fault_count: int = 0
    last_reference: tuple[float, float, float, float] | None = None
    """TRACK: (t_s, vx, vy, vz) of the last tick's reference, for its acceleration."""


def _own_finite(snap: Snapshot) -> bool:
    o = snap.own
    return math.isfinite(
        snap.t_s + o.x_m + o.y_m + o.z_m + o.yaw_rad + o.vx_m_s + o.vy_m_s + o.vz_m_s
    )


def _fault(
    snap: Snapshot, state: ControllerState, reason: str
) -> tuple[ControlOutput, ControllerState]:
    count = state.fault_count + 1
    diagnostics = Diagnostics(
        t_s=snap.t_s,
        mode=snap.objective.mode,
        tasks=(),
        command=ZERO_VELOCITY,
        saturated=False,
        collision_ids=(),
        faults=(reason,),
        fault_count=count,
    )
    output = ControlOutput(ZERO_VELOCITY, None, diagnostics)
    return output, ControllerState(state.engaged_ids, count, None)


MAX_ACCEL_GAP_S = 0.5
"""A reference older than this gives no acceleration (a stalled tick, a new TRACK leg)."""


def _reference_accel(
    snap: Snapshot, last: tuple[float, float, float, float] | None
) -> tuple[tuple[float, float, float], tuple[float, float, float, float] | None]:
    """The TRACK reference's acceleration from its change since the last tick, and what to keep."""
    ref = snap.objective.reference
    if snap.objective.mode is not ControlMode.TRACK or ref is None:
        return (0.0, 0.0, 0.0), None
    now = (snap.t_s, ref.vx_m_s, ref.vy_m_s, ref.vz_m_s)
    if not all(math.isfinite(v) for v in now):
        return (0.0, 0.0, 0.0), None
    if last is None or not 0.0 < snap.t_s - last[0] <= MAX_ACCEL_GAP_S:
        return (0.0, 0.0, 0.0), now
    dt = snap.t_s - last[0]
    return ((now[1] - last[1]) / dt, (now[2] - last[2]) / dt, (now[3] - last[3]) / dt), now


def _command(terms: list[TaskTerm], params: ControllerParams, snap: Snapshot) -> Vec4:
    composed = compose(terms, params.composition, params.damping_threshold)
    return saturate(composed.contributions, snap.envelope)[0]


def _activate_barriers(
    terms: list[TaskTerm], fence: tuple[int, ...], params: ControllerParams, snap: Snapshot
) -> list[TaskTerm]:
    """The fence's barrier terms with their activation (geofence module docstring): from the
    command of the stack without them, then once more from the command with them (a corner:
    the first edge's push may break the second's barrier); an activation only grows."""
    band = params.fence_band_m_s
    off = [t._replace(activation=0.0) if i in fence else t for i, t in enumerate(terms)]
    u = _command(off, params, snap)
    active = {i: barrier_activation(terms[i], u, band) for i in fence}
    if not any(active.values()):
        return off
    first = [t._replace(activation=active[i]) if i in fence else t for i, t in enumerate(terms)]
    u = _command(first, params, snap)
    for i in fence:
        active[i] = max(active[i], barrier_activation(terms[i], u, band))
    return [t._replace(activation=active[i]) if i in fence else t for i, t in enumerate(terms)]


def control_step(
    snap: Snapshot, params: ControllerParams, state: ControllerState
) -> tuple[ControlOutput, ControllerState]:
    """One tick: the command for `snap` and the state for the next tick."""
    try:
        if not _own_finite(snap):
            return _fault(snap, state, "non-finite input: own state or time")
        accel, last_reference = _reference_accel(snap, state.last_reference)
        stack = build_stack(snap, params, state.engaged_ids, accel)
        own = snap.own
        p = (own.x_m, own.y_m, own.z_m, own.yaw_rad)
        terms = [task.term(p) for task in stack.tasks]
        if stack.fence_indices:
            terms = _activate_barriers(terms, stack.fence_indices, params, snap)
        composed = compose(terms, params.composition, params.damping_threshold)
        u, scales = saturate(composed.contributions, snap.envelope)
        if not math.isfinite(u[0] + u[1] + u[2] + u[3]):
            return _fault(snap, state, "non-finite output")
    except NonFiniteInput as exc:
        return _fault(snap, state, f"non-finite input: {exc}")
    except Exception as exc:  # the control loop must not die on a bad tick
        logger.exception("drone %d: controller failed at t=%.3f s", snap.drone_id, snap.t_s)
        return _fault(snap, state, f"internal error: {type(exc).__name__}: {exc}")
    command = VelocityEnu(u[0], u[1], u[2], u[3])
    reports = tuple(
        TaskReport(term.name, len(term.jacobian), term.error, term.activation, scale)
        for term, scale in zip(terms, scales, strict=True)
    )
    diagnostics = Diagnostics(
        t_s=snap.t_s,
        mode=snap.objective.mode,
        tasks=reports,
        command=command,
        saturated=any(scale < 1.0 for scale in scales),
        collision_ids=stack.collision_ids,
        faults=(),
        fault_count=state.fault_count,
    )
    output = ControlOutput(command, stack.gimbal_pitch_rad, diagnostics)
    return output, ControllerState(stack.engaged_ids, state.fault_count, last_reference)


class Controller:
    """One drone's controller: call `step` once per control tick."""

    def __init__(self, params: ControllerParams | None = None) -> None:
        self.params = params or ControllerParams()
        self.state = ControllerState()
        self._fault_kinds_logged: set[str] = set()

    @property
    def fault_count(self) -> int:
        return self.state.fault_count

    def step(self, snap: Snapshot) -> ControlOutput:
        output, self.state = control_step(snap, self.params, self.state)
        for fault in output.diagnostics.faults:
            kind = fault.split(":")[0]
            if kind not in self._fault_kinds_logged:  # once per kind; the count is in diagnostics
                self._fault_kinds_logged.add(kind)
                logger.warning("drone %d: %s (zero command sent)", snap.drone_id, fault)
        return output
