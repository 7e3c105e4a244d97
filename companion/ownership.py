"""Who flies the vehicle: a small pure state machine fed by what the autopilot reports.

    state, out = step(state, inputs, config)      # once per control tick
    state = took_control(state, t_s, ok)          # when a take-control request has finished
    state = released(state)                       # when the companion itself asks for LAND / RTL

The holder (`swarmcore.wire.ControlHolder`):

    NONE -----------(mission wants the vehicle: request)---------> COMPANION (on success)
    COMPANION --(mode the companion did not ask for)-------------> PILOT
    COMPANION --(HOLD while our own setpoint stream had stalled)--> FAILSAFE
    FAILSAFE ---(bounded retakes, while nobody else changed mode)-> COMPANION
    FAILSAFE ---(any other mode change) -------------------------> PILOT
    PILOT ------(operator's resume)------------------------------> COMPANION (on success)
    COMPANION --(the companion asks for LAND / RTL)--------------> NONE

A mode change the companion did not ask for, whoever made it (a pilot's RC switch, a GCS, the
autopilot's own RTL or LAND for battery, geofence or link loss), hands the vehicle over: the
companion stops streaming and never takes it back on its own. The one exception is the failsafe
hold that its own stalled stream caused (PX4 with COM_OBL_RC_ACT = Hold; ArduCopter does not
change mode on GUID_TIMEOUT), retaken a bounded number of times. After a link outage the mode is
read before anything is asked: a vehicle found in RTL stays in RTL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from companion.vehicle.autopilot import FlightMode
from swarmcore.wire import ControlHolder


@dataclass(frozen=True, slots=True)
class OwnershipConfig:
    """Bounds on taking the vehicle back (seconds of vehicle time)."""

    max_retakes: int = 3
    """Take-control requests allowed per `retake_window_s` after a failsafe hold or a failure."""
    retake_window_s: float = 60.0
    retake_spacing_s: float = 3.0


@dataclass(frozen=True, slots=True)
class OwnershipState:
    holder: ControlHolder = ControlHolder.NONE
    requesting: bool = False  # a take-control request is being carried out
    asked_once: bool = False  # the first take-control request (the take-off) has been made
    requests_s: tuple[float, ...] = ()  # when later requests were made, inside the window
    next_request_s: float = -math.inf
    link_lost: bool = False  # the link went down while we held or wanted the vehicle
    reason: str = ""


@dataclass(frozen=True, slots=True)
class OwnershipInputs:
    t_s: float
    link_ok: bool
    mode: FlightMode
    airborne: bool
    stream_gap_s: float  # the longest gap in our setpoint stream over the last few seconds,
    # ongoing included (a failsafe mode shows in the heartbeat up to a second after its cause)
    wants_control: bool  # the mission has an objective for the vehicle to fly
    stall_hold_gap_s: float | None = None  # a gap this long may make the autopilot hold by
    # itself (AutopilotStrategy.stall_hold_gap_s); None: its HOLD is always somebody's
    resume: bool = False  # the operator said to take the vehicle back


@dataclass(frozen=True, slots=True)
class OwnershipOutput:
    holder: ControlHolder
    in_control: bool  # the vehicle follows our setpoints now: stream them
    request_take_control: bool = False
    event: str | None = None  # what changed, for the log


def in_control(state: OwnershipState, mode: FlightMode) -> bool:
    """The vehicle follows our setpoints: ours, and in OFFBOARD / GUIDED."""
    return state.holder is ControlHolder.COMPANION and mode is FlightMode.OFFBOARD


def _hand_over(state: OwnershipState, holder: ControlHolder, reason: str) -> OwnershipState:
    return replace(state, holder=holder, reason=reason)


def _observe(
    state: OwnershipState, inputs: OwnershipInputs, config: OwnershipConfig
) -> tuple[OwnershipState, str | None]:
    """Judge the mode the vehicle reports against who we think holds it."""
    mode, holder = inputs.mode, state.holder
    if state.requesting:
        return state, None  # our own mode changes are under way
    if holder is ControlHolder.COMPANION and mode is not FlightMode.OFFBOARD:
        after_outage = state.link_lost
        hold_gap_s = inputs.stall_hold_gap_s
        stalled = hold_gap_s is not None and (after_outage or inputs.stream_gap_s >= hold_gap_s)
        if mode is FlightMode.HOLD and stalled:
            why = "the link outage" if after_outage else "our setpoint stall"
            state = _hand_over(state, ControlHolder.FAILSAFE, f"failsafe hold after {why}")
        else:
            state = _hand_over(state, ControlHolder.PILOT, f"mode {mode.value} not ours")
        return state, state.reason
    if holder is ControlHolder.FAILSAFE and mode not in (FlightMode.HOLD, FlightMode.OFFBOARD):
        state = _hand_over(state, ControlHolder.PILOT, f"mode {mode.value} after the failsafe")
        return state, state.reason
    return state, None


def step(
    state: OwnershipState, inputs: OwnershipInputs, config: OwnershipConfig
) -> tuple[OwnershipState, OwnershipOutput]:
    """The holder after this tick's report, and whether to ask for the vehicle now."""
    if not inputs.link_ok:
        if state.holder is not ControlHolder.NONE and not state.link_lost:
            state = replace(state, link_lost=True)
        return state, OwnershipOutput(state.holder, in_control=False)
    state, event = _observe(state, inputs, config)
    state = replace(state, link_lost=False)
    ours = in_control(state, inputs.mode)
    if state.requesting or ours or not inputs.wants_control:
        return state, OwnershipOutput(state.holder, ours, event=event)
    if state.holder is ControlHolder.PILOT and not inputs.resume:
        return state, OwnershipOutput(state.holder, False, event=event)
    if state.holder is ControlHolder.FAILSAFE and not inputs.airborne:
        return state, OwnershipOutput(state.holder, False, event=event)
    # NONE (first take-off, or a retry), FAILSAFE (bounded retake), PILOT with the resume.
    window = tuple(s for s in state.requests_s if inputs.t_s - s < config.retake_window_s)
    first = not state.asked_once
    if not inputs.resume and (
        inputs.t_s < state.next_request_s or (not first and len(window) >= config.max_retakes)
    ):
        return replace(state, requests_s=window), OwnershipOutput(state.holder, False, event=event)
    state = replace(
        state,
        requesting=True,
        asked_once=True,
        requests_s=window if first or inputs.resume else (*window, inputs.t_s),
        next_request_s=inputs.t_s + config.retake_spacing_s,
    )
    what = "resume: taking control" if inputs.resume else f"taking control ({state.holder.value})"
    event = what if event is None else f"{event}; {what}"
    return state, OwnershipOutput(state.holder, False, request_take_control=True, event=event)


def took_control(state: OwnershipState, ok: bool) -> OwnershipState:
    """A take-control request has finished: the vehicle is ours, or not (holder unchanged)."""
    if ok:
        return replace(state, holder=ControlHolder.COMPANION, requesting=False, reason="")
    return replace(state, requesting=False)


def released(state: OwnershipState) -> OwnershipState:
    """The companion itself hands the vehicle to the autopilot (LAND, RTL): no takeover."""
    return replace(state, holder=ControlHolder.NONE, requesting=False, reason="released")
