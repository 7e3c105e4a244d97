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
    track: TrackMemory | None = None
    """TRACK: the last reference and the error integral (corner anticipation, lag)."""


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


@dataclass(frozen=True, slots=True)
class TrackMemory:
    """TRACK: the last tick's time and reference velocity, since when that velocity has been
    steady, and the adapted feed-forward gain."""

    t_s: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    steady_since_s: float
    extra_gain: float = 0.0  # c: the feed-forward is (1 + c) w_dot horizontally


ADAPT_MIN_SPEED_M_S = 1.0
"""The feed-forward gain adapts only while the reference moves at least this fast ..."""
ADAPT_DWELL_S = 3.0
"""... at a steady velocity for this long (after a lane end, its transient has died out)."""
STEADY_ACCEL_M_S2 = 0.05


def _track_feedforward(
    snap: Snapshot, params: ControllerParams, last: TrackMemory | None
) -> tuple[tuple[float, float, float], TrackMemory | None]:
    """What TRACK adds to w_dot, and what to keep (nothing outside TRACK or after a gap):
    lead x w_ddot, w_ddot the reference's velocity change since the last tick, its norm capped
    at `track_lead_max_accel_m_s2` (corner anticipation); + c x w_dot horizontally, c adapted
    by dc/dt = rate x (the along-track error, m) while the reference has moved steadily for
    ADAPT_DWELL_S (a vehicle whose velocity settles below the command, PX4's PID against drag,
    lags along every lane otherwise); c within [0, track_gain_max]."""
    ref = snap.objective.reference
    if snap.objective.mode is not ControlMode.TRACK or ref is None:
        return (0.0, 0.0, 0.0), None
    if not all(math.isfinite(v) for v in (snap.t_s, ref.vx_m_s, ref.vy_m_s, ref.vz_m_s)):
        return (0.0, 0.0, 0.0), None
    if last is None or not 0.0 < snap.t_s - last.t_s <= MAX_ACCEL_GAP_S:
        extra = 0.0 if last is None else last.extra_gain
        memory = TrackMemory(snap.t_s, ref.vx_m_s, ref.vy_m_s, ref.vz_m_s, snap.t_s, extra)
        return (0.0, 0.0, 0.0), memory
    dt = snap.t_s - last.t_s
    ax = (ref.vx_m_s - last.vx_m_s) / dt
    ay = (ref.vy_m_s - last.vy_m_s) / dt
    az = (ref.vz_m_s - last.vz_m_s) / dt
    accel = math.sqrt(ax * ax + ay * ay + az * az)
    steady_since = last.steady_since_s if accel <= STEADY_ACCEL_M_S2 else snap.t_s
    if accel > params.track_lead_max_accel_m_s2:
        scale = params.track_lead_max_accel_m_s2 / accel
        ax, ay, az = ax * scale, ay * scale, az * scale
    c = last.extra_gain
    speed = math.hypot(ref.vx_m_s, ref.vy_m_s)
    if speed >= ADAPT_MIN_SPEED_M_S and snap.t_s - steady_since >= ADAPT_DWELL_S:
        along_m = (ref.x_m - snap.own.x_m) * ref.vx_m_s + (ref.y_m - snap.own.y_m) * ref.vy_m_s
        c += params.track_gain_rate_1_m_s * along_m / speed * dt
        c = min(params.track_gain_max, max(0.0, c))
    memory = TrackMemory(snap.t_s, ref.vx_m_s, ref.vy_m_s, ref.vz_m_s, steady_since, c)
    lead = params.track_lead_s
    return (
        lead * ax + c * ref.vx_m_s,
        lead * ay + c * ref.vy_m_s,
        lead * az,
    ), memory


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
        feedforward, track = _track_feedforward(snap, params, state.track)
        stack = build_stack(snap, params, state.engaged_ids, feedforward)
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
    return output, ControllerState(stack.engaged_ids, state.fault_count, track)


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
