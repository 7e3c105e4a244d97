"""The mission state machine: a pure transition function, time injected.

    state, output = step(state, inputs, config)

No I/O, no clock, no logging: everything it does is in `output` (the control objective, where
the camera aims, alerts to publish, vehicle requests, events to log). docs/mission.md has the
diagram and the definitions; in short:

    WAIT -> TAKEOFF -> PATROL <-> INSPECT (Phase 2) -> IDENTIFY (Phase 3) -> PATROL ...
    PATROL (patrol finished) -> RETURN -> LAND -> LANDED
    any airborne phase: link lost -> LINK_LOST; abort -> LAND; return / low energy /
    keep-in breach -> RETURN; critical battery -> LAND; teammate lost -> ring re-formed
    (or RETURN with TeammateLostPolicy.RETURN).
    on energy: RETURN -> LAND -> AWAIT_SWAP (on the ground, fresh battery + operator's RESUME)
    -> TAKEOFF -> PATROL from where it broke off.

Whether the vehicle is the companion's to fly is not decided here but by `companion.ownership`
(fed with the mission's objective): the machine only learns it (`VehicleStatus.in_control`).

Over 500 lines on purpose: one transition function, one handler per phase, sharing the tick's
context and the phase-entry helper; a phase's rules read best next to the others it hands over
to. The target book (`targets.py`) and the types (`types.py`) are apart already.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from companion.control.formation import default_ring_radius_m
from companion.control.references import orbit_reference
from companion.control.tasks.ring import ring_slot_xy
from companion.control.types import Objective, OwnState, Reference, RingSpec, Target
from companion.energy import HomeLeg, home_need_frac
from companion.mission import targets as book
from companion.mission.types import (
    Action,
    Candidate,
    Identification,
    Inspection,
    LogEvent,
    MissionConfig,
    MissionInputs,
    MissionOutput,
    MissionState,
    PatrolClock,
    PatrolTrajectory,
    PhaseChange,
    PublishAlert,
    RequestVehicle,
    TargetRecord,
    TargetStatus,
    TeammateLostPolicy,
    Vec3,
    VehicleRequest,
)
from companion.perception.camera import in_view, pointing_at
from companion.perception.detector import Detection
from swarmcore.wire import (
    AlertKind,
    CommandKind,
    MissionCommand,
    MissionStart,
    Phase,
    TargetAlert,
    make_target_id,
)

AIRBORNE = frozenset(
    {Phase.TAKEOFF, Phase.PATROL, Phase.INSPECT, Phase.IDENTIFY, Phase.RETURN, Phase.LAND}
)
_MISSION_WORK = frozenset({Phase.PATROL, Phase.INSPECT, Phase.IDENTIFY})


@dataclass
class _Tick:
    """One call's working context: the inputs and the actions collected so far."""

    inputs: MissionInputs
    config: MissionConfig
    actions: list[Action] = field(default_factory=list)
    resume: bool = False  # the operator's RESUME came in this tick

    @property
    def t_s(self) -> float:
        return self.inputs.t_s

    def log(self, kind: str, detail: str) -> None:
        self.actions.append(LogEvent(kind, detail))

    def alert(
        self,
        kind: AlertKind,
        record: TargetRecord,
        confidence: float,
        ring_radius_m: float | None = None,
    ) -> None:
        self.actions.append(
            PublishAlert(
                TargetAlert(
                    sender=self.config.drone_id,
                    t_s=self.t_s,
                    kind=kind,
                    target_id=record.target_id,
                    x_m=record.x_m,
                    y_m=record.y_m,
                    z_m=record.z_m,
                    confidence=min(1.0, max(0.0, confidence)),
                    detector=record.detector,
                    ring_radius_m=ring_radius_m,
                )
            )
        )
        self.log(
            "alert", f"{kind.value} {record.target_id} at ({record.x_m:.1f}, {record.y_m:.1f})"
        )

    def request(self, request: VehicleRequest) -> None:
        self.actions.append(RequestVehicle(request))


def _enter(state: MissionState, phase: Phase, tick: _Tick, reason: str) -> MissionState:
    if phase is not state.phase:
        tick.log("phase", f"{state.phase.value} -> {phase.value}: {reason}")
        tick.actions.append(PhaseChange(state.phase, phase, reason))
    return replace(state, phase=phase, since_s=tick.t_s, reason=reason)


def _own_xyz(own: OwnState) -> Vec3:
    return (own.x_m, own.y_m, own.z_m)


def _patrol_altitude_m(
    patrol: PatrolTrajectory | None, state: MissionState, own: OwnState
) -> float:
    if patrol is None:
        return own.z_m
    tau = state.patrol_clock.tau_paused_s if state.patrol_clock else patrol.start_time_s
    return patrol.sample(tau)[0][2]


def step(
    state: MissionState, inputs: MissionInputs, config: MissionConfig
) -> tuple[MissionState, MissionOutput]:
    """The next state and what to do now. Pure: same arguments, same answer."""
    tick = _Tick(inputs, config)
    state = _absorb_alerts(state, tick)
    state, abort, go_home = _absorb_commands(state, tick)
    state = _failsafes(state, tick, abort, go_home)
    state, output = _PHASES[state.phase](state, tick)
    return state, replace(output, actions=tuple(tick.actions))


# -- inputs folded into the state ------------------------------------------------------------


def _absorb_alerts(state: MissionState, tick: _Tick) -> MissionState:
    targets = state.targets
    radius_m = tick.config.association_radius_m
    for alert in tick.inputs.alerts:
        if alert.sender == tick.config.drone_id:
            continue
        targets, _ = book.absorb_alert(targets, alert, radius_m)
    if targets is state.targets:
        return state
    inspection, identification = state.inspection, state.identification
    if inspection is not None:
        inspection = replace(inspection, target_id=book.canonical(targets, inspection.target_id))
    if identification is not None:
        identification = replace(
            identification, target_id=book.canonical(targets, identification.target_id)
        )
    return replace(state, targets=targets, inspection=inspection, identification=identification)


def _absorb_commands(state: MissionState, tick: _Tick) -> tuple[MissionState, bool, bool]:
    abort = go_home = False
    for command in tick.inputs.commands:
        if isinstance(command, MissionStart):
            state = replace(state, start_at_unix_s=command.start_unix_s)
            tick.log("command", f"start at {command.start_unix_s:.1f}")
        elif isinstance(command, MissionCommand):
            tick.log("command", f"{command.kind.value}: {command.reason}")
            abort |= command.kind is CommandKind.ABORT
            go_home |= command.kind is CommandKind.RETURN
            tick.resume |= command.kind is CommandKind.RESUME
    return state, abort, go_home


def _failsafes(state: MissionState, tick: _Tick, abort: bool, go_home: bool) -> MissionState:
    """Link loss, operator commands, battery, keep-in and lost teammates, in that order."""
    inputs, config = tick.inputs, tick.config
    for drone_id in inputs.lost_teammates:
        tick.log("teammate_lost", f"drone {drone_id}")
    state = _orphan_suspicions(state, inputs.lost_teammates)
    if state.phase is Phase.LANDED:
        return state
    if state.phase is Phase.WAIT:
        if abort or go_home:
            return _enter(state, Phase.LANDED, tick, "mission cancelled before take-off")
        return state
    if state.phase is Phase.AWAIT_SWAP:  # on the ground: a link loss (a swap reboots the
        if abort or go_home:  # autopilot) only delays the resume
            return _enter(state, Phase.LANDED, tick, "mission ended while awaiting a battery swap")
        return state
    if state.phase is Phase.LINK_LOST:
        # held until the link is back (nothing reaches the vehicle before): abort wins
        if abort or go_home:
            held = CommandKind.ABORT if abort else CommandKind.RETURN
            if state.held_command is not CommandKind.ABORT:
                state = replace(state, held_command=held)
        return state  # its own handler decides what the link coming back means
    if not inputs.vehicle.link_ok:
        before = replace(state, patrol_clock=_paused(state, tick.t_s))
        lost = replace(before, link_lost_s=tick.t_s, before_link_loss=before)
        return _enter(lost, Phase.LINK_LOST, tick, "vehicle link lost")
    if not inputs.vehicle.airborne and state.phase in (_MISSION_WORK | {Phase.RETURN}):
        return _enter(state, _grounded(state), tick, "the vehicle is on the ground")
    if abort and state.phase is not Phase.LAND:
        tick.request(VehicleRequest.LAND)
        state = replace(state, swap_after_landing=False)
        return _enter(state, Phase.LAND, tick, "operator abort")
    battery = inputs.battery_frac
    if (
        battery is not None
        and battery <= config.land_battery_frac
        and state.phase is not Phase.LAND
    ):
        tick.request(VehicleRequest.LAND)
        state = _energy_landing(state, tick)
        return _enter(state, Phase.LAND, tick, f"critical battery {battery:.0%}")
    if state.phase in (Phase.RETURN, Phase.LAND):
        return state
    if go_home:
        return _go_home(state, tick, "operator return")
    low_energy = _low_energy(state, tick)
    if low_energy is not None:
        state = _energy_landing(state, tick)
        return _go_home(state, tick, low_energy)
    own = inputs.own
    if config.keep_in is not None and own is not None:
        inside_m, _, _ = config.keep_in.signed_distance_m(own.x_m, own.y_m)
        if inside_m < -config.keep_in_margin_m:
            return _go_home(state, tick, f"keep-in breach ({-inside_m:.1f} m outside)")
    if (
        inputs.lost_teammates
        and config.on_teammate_lost is TeammateLostPolicy.RETURN
        and state.phase in _MISSION_WORK
    ):
        lost_ids = ", ".join(str(d) for d in inputs.lost_teammates)
        return _go_home(state, tick, f"teammate lost ({lost_ids})")
    return state


def _low_energy(state: MissionState, tick: _Tick) -> str | None:
    """Why the drone must go home now for its battery, or None.

    With a measured drain: when what is left no longer covers the way home as RETURN flies it
    (straight to home at the patrol height, then the descent) with the margin, plus the
    reserve. Without one (no current reported, capacity not known yet): the fixed level."""
    inputs, config = tick.inputs, tick.config
    battery = inputs.battery_frac
    if battery is None:
        return None
    drain, own, home = inputs.drain_frac_per_s, inputs.own, state.home
    if drain is None or own is None or home is None:
        if battery <= config.return_battery_frac:
            return f"low battery {battery:.0%} (no measured drain: fixed level)"
        return None
    altitude_m = _patrol_altitude_m(inputs.patrol, state, own)
    distance_m = math.dist(_own_xyz(own), (home[0], home[1], altitude_m))
    leg = HomeLeg(config.return_speed_m_s, config.land_speed_m_s, config.energy_margin_frac,
                  config.reserve_frac)
    need = home_need_frac(drain, distance_m, altitude_m - home[2], leg)
    if battery > need:
        return None
    return (f"low energy: {100 * battery:.0f} % left, {100 * need:.0f} % needed to get home "
            f"with the {100 * config.reserve_frac:.0f} % reserve")


def _energy_landing(state: MissionState, tick: _Tick) -> MissionState:
    """An energy landing waits for a swap: unless the config says not, or the patrol is done
    (its end reached, or only the transit home after the coverage part is left: then the patrol
    counts as finished, on disk and on the bus, and nothing is left to resume)."""
    config, clock = tick.config, state.patrol_clock
    covered = (
        config.coverage_end_s is not None
        and clock is not None
        and clock.tau_s(tick.t_s) >= config.coverage_end_s
    )
    if covered and not state.patrol_done:
        state = replace(state, patrol_done=True)
    return replace(state, swap_after_landing=config.await_swap and not state.patrol_done)


def _grounded(state: MissionState) -> Phase:
    """Where a drone on the ground goes: waiting for a fresh battery after an energy return."""
    return Phase.AWAIT_SWAP if state.swap_after_landing else Phase.LANDED


def restored(tau_s: float, reason: str) -> MissionState:
    """A companion restarted with its patrol progress on disk: waiting for the swap's RESUME."""
    return MissionState(phase=Phase.AWAIT_SWAP, patrol_clock=PatrolClock(tau_s), reason=reason)


def _orphan_suspicions(state: MissionState, lost: tuple[int, ...]) -> MissionState:
    """What a lost teammate suspected but never settled is open to anyone again."""
    if not lost:
        return state
    targets = tuple(
        replace(t, orphaned=True)
        if t.status is TargetStatus.SUSPECTED and t.detector in lost and not t.pending
        else t
        for t in state.targets
    )
    return replace(state, targets=targets)


def _paused(state: MissionState, t_s: float) -> PatrolClock | None:
    clock = state.patrol_clock
    return clock.pause(t_s) if clock is not None and clock.running else clock


def _go_home(state: MissionState, tick: _Tick, reason: str) -> MissionState:
    state = replace(
        state, patrol_clock=_paused(state, tick.t_s), inspection=None, identification=None
    )
    return _enter(state, Phase.RETURN, tick, reason)


# -- phases ----------------------------------------------------------------------------------

_Result = tuple[MissionState, MissionOutput]


def _wait(state: MissionState, tick: _Tick) -> _Result:
    inputs, config = tick.inputs, tick.config
    idle = MissionOutput(Phase.WAIT, None)
    if inputs.patrol is None or inputs.own is None:
        return state, idle
    if not (inputs.vehicle.link_ok and inputs.vehicle.ready):
        return state, idle
    if inputs.battery_frac is not None and inputs.battery_frac <= config.return_battery_frac:
        return state, idle
    if config.wait_for_start:
        start = state.start_at_unix_s
        now = inputs.wall_unix_s
        if start is None or (now is not None and now < start):
            return state, idle
    own = inputs.own
    state = replace(
        state,
        home=_own_xyz(own),
        patrol_clock=PatrolClock(inputs.patrol.start_time_s),
    )
    state = _enter(state, Phase.TAKEOFF, tick, "plan and vehicle ready")
    return _takeoff(state, tick)


def _takeoff(state: MissionState, tick: _Tick) -> _Result:
    own, config, home = tick.inputs.own, tick.config, state.home
    if own is None or home is None:
        return state, MissionOutput(Phase.TAKEOFF, None)
    altitude_m = _patrol_altitude_m(tick.inputs.patrol, state, own)
    if own.z_m >= altitude_m - config.takeoff_tolerance_m:
        state = _enter(state, Phase.PATROL, tick, "at patrol altitude")
        return _patrol(state, tick)
    if tick.t_s - state.since_s > config.takeoff_timeout_s:
        tick.request(VehicleRequest.LAND)
        state = _enter(state, Phase.LAND, tick, "take-off timed out")
        return _land(state, tick)
    x_m, y_m, _ = home
    return state, MissionOutput(Phase.TAKEOFF, Objective.goto(x_m, y_m, altitude_m))


def _patrol(state: MissionState, tick: _Tick) -> _Result:
    inputs, config = tick.inputs, tick.config
    own, patrol = inputs.own, inputs.patrol
    if own is None:
        return state, MissionOutput(Phase.PATROL, None)
    if patrol is None or state.patrol_clock is None:
        return _go_home_now(state, tick, "no patrol trajectory")
    state, recruited = _answer_recruitment(state, tick)
    if recruited:
        return _identify(state, tick)
    state, triggered = _follow_candidates(state, tick)
    if triggered is not None:
        return _start_inspection(state, tick, triggered)
    clock = state.patrol_clock
    assert clock is not None
    if clock.running and not inputs.vehicle.in_control:
        # The vehicle is not flying our setpoints (its failsafe hold, a pilot): the lanes it
        # misses now are not covered, so the patrol waits and is rejoined where it stopped.
        clock = clock.pause(tick.t_s)
        state = replace(state, patrol_clock=clock)
        tick.log("patrol", f"patrol paused at tau = {clock.tau_paused_s:.1f} s: not in control")
    if not clock.running and clock.tau_paused_s < patrol.end_time_s:  # rejoin, unless done
        # Back to w(tau paused), settled there, before tau runs again (from rest, `PatrolClock`
        # eases its rate in): switching to TRACK on the way in, maybe against the lane's
        # direction, left a lagging vehicle overshooting its reference by up to 16 m.
        (x_m, y_m, z_m, yaw_rad), _ = patrol.sample(clock.tau_paused_s)
        away_m = math.dist(_own_xyz(own), (x_m, y_m, z_m))
        speed_m_s = math.hypot(own.vx_m_s, own.vy_m_s)
        if (
            away_m > config.rejoin_tolerance_m
            or speed_m_s > config.rejoin_speed_m_s
            or not inputs.vehicle.in_control
        ):
            objective = Objective.goto(x_m, y_m, z_m, yaw_rad=yaw_rad)
            return state, MissionOutput(Phase.PATROL, objective, patrol_time_s=clock.tau_paused_s)
        clock = clock.run_from(tick.t_s, config.rejoin_ramp_s)
        state = replace(state, patrol_clock=clock)
        tick.log("patrol", f"patrol runs from tau = {clock.tau_paused_s:.1f} s")
    tau_s = clock.tau_s(tick.t_s)
    ended = [e for e in config.sortie_ends_s if clock.tau_paused_s < e <= tau_s]
    if ended:  # the plan's sortie is flown: home for a new battery (`_energy_landing`)
        state = _energy_landing(state, tick)
        return _go_home_now(state, tick, f"planned sortie ends at tau = {ended[0]:.1f} s")
    if tau_s >= patrol.end_time_s:
        pending = _next_pending(state, own)
        if pending is not None:
            return _start_inspection(state, tick, pending)
        state = replace(state, patrol_done=True)
        return _go_home_now(state, tick, "patrol finished")
    (x_m, y_m, z_m, yaw_rad), (vx, vy, vz, yaw_rate) = patrol.sample(tau_s)
    rate = clock.rate(tick.t_s)  # d tau / dt: w(tau(t))'s velocity is w_dot(tau) x rate
    reference = Reference(x_m, y_m, z_m, rate * vx, rate * vy, rate * vz, yaw_rad=yaw_rad,
                          yaw_rate_rad_s=rate * yaw_rate)
    return state, MissionOutput(Phase.PATROL, Objective.track(reference), patrol_time_s=tau_s)


def _go_home_now(state: MissionState, tick: _Tick, reason: str) -> _Result:
    return _return(_go_home(state, tick, reason), tick)


def _answer_recruitment(state: MissionState, tick: _Tick) -> tuple[MissionState, bool]:
    """A teammate's CONFIRMED alert within the recruit distance brings a patrolling drone in."""
    own = tick.inputs.own
    assert own is not None
    for alert in tick.inputs.alerts:
        if alert.kind is not AlertKind.CONFIRMED or alert.sender == tick.config.drone_id:
            continue
        record = book.find(state.targets, alert.target_id)
        if record is None or record.status is not TargetStatus.CONFIRMED or record.abandoned:
            continue
        if math.hypot(record.x_m - own.x_m, record.y_m - own.y_m) > tick.config.recruit_distance_m:
            continue
        if not _straight_path_inside(tick.config, own, (record.x_m, record.y_m)):
            continue  # e.g. still in its launch corridor: the CONFIRMED alert repeats
        radius_m = record.ring_radius_m or default_ring_radius_m(1, tick.config.sigma_ca_m)
        return _begin_identification(state, tick, record, radius_m, owner=False), True
    return state, False


def _straight_path_inside(
    config: MissionConfig, own: OwnState, goal: tuple[float, float], step_m: float = 5.0
) -> bool:
    """Whether the straight way to `goal` stays inside the keep-in (the area and the launch
    corridors are not convex: from a corridor, the way to a target may cross the outside)."""
    keep_in = config.keep_in
    if keep_in is None:
        return True
    length_m = math.hypot(goal[0] - own.x_m, goal[1] - own.y_m)
    steps = max(1, math.ceil(length_m / step_m))
    for i in range(steps + 1):
        f = i / steps
        x_m = own.x_m + f * (goal[0] - own.x_m)
        y_m = own.y_m + f * (goal[1] - own.y_m)
        if keep_in.signed_distance_m(x_m, y_m)[0] < 0.0:
            return False
    return True


def _begin_identification(
    state: MissionState, tick: _Tick, record: TargetRecord, radius_m: float, owner: bool
) -> MissionState:
    own = tick.inputs.own
    assert own is not None
    altitude_m = _patrol_altitude_m(tick.inputs.patrol, state, own)
    identification = Identification(
        record.target_id,
        (record.x_m, record.y_m, record.z_m),
        radius_m,
        altitude_m,
        owner,
        tick.t_s,
        last_alert_s=tick.t_s if owner else -math.inf,
    )
    state = replace(
        state,
        patrol_clock=_paused(state, tick.t_s),
        inspection=None,
        identification=identification,
    )
    role = "owner" if owner else "recruited"
    return _enter(state, Phase.IDENTIFY, tick, f"{role} for {record.target_id}")


def _ignored(state: MissionState, detection: Detection, radius_m: float) -> bool:
    """Detections of targets already dealt with (or being dealt with) start nothing new."""
    record = book.nearest(state.targets, detection.x_m, detection.y_m, radius_m)
    if record is None:
        return False
    if record.status is TargetStatus.SUSPECTED and record.orphaned:
        return False
    return record.status is not TargetStatus.DISMISSED or record.dismissed_by_me


def _follow_candidates(state: MissionState, tick: _Tick) -> tuple[MissionState, Candidate | None]:
    """Candidates seen in successive frames; the first to reach m frames is returned."""
    detections = tick.inputs.detections
    if detections is None:
        return state, None
    radius_m = tick.config.association_radius_m
    busy_centre: Vec3 | None = None
    if state.inspection is not None:
        busy_centre = state.inspection.centre
    elif state.identification is not None:
        busy_centre = state.identification.centre
    fresh = [
        d
        for d in detections
        if not _ignored(state, d, radius_m)
        and not (
            busy_centre is not None
            and math.hypot(d.x_m - busy_centre[0], d.y_m - busy_centre[1]) <= radius_m
        )
    ]
    followed: list[Candidate] = []
    for candidate in state.candidates:
        match = min(
            (
                d
                for d in fresh
                if math.hypot(d.x_m - candidate.x_m, d.y_m - candidate.y_m) <= radius_m
            ),
            key=lambda d: math.hypot(d.x_m - candidate.x_m, d.y_m - candidate.y_m),
            default=None,
        )
        if match is None:
            continue  # not seen in this frame: no longer "successive"
        fresh.remove(match)
        n = candidate.frames
        followed.append(
            Candidate(
                (candidate.x_m * n + match.x_m) / (n + 1),
                (candidate.y_m * n + match.y_m) / (n + 1),
                (candidate.z_m * n + match.z_m) / (n + 1),
                n + 1,
                max(candidate.confidence, match.confidence),
            )
        )
    followed.extend(Candidate(d.x_m, d.y_m, d.z_m, 1, d.confidence) for d in fresh)
    triggered = next((c for c in followed if c.frames >= tick.config.confirmation_frames), None)
    remaining = tuple(c for c in followed if c is not triggered)
    return replace(state, candidates=remaining), triggered


def _new_target(
    state: MissionState, tick: _Tick, candidate: Candidate
) -> tuple[MissionState, TargetRecord]:
    """A record for a candidate that reached m frames: a known one there (a teammate's
    dismissal, a lost teammate's suspicion) keeps its id; otherwise a new id."""
    known = book.nearest(
        state.targets, candidate.x_m, candidate.y_m, tick.config.association_radius_m
    )
    if known is not None:
        record = replace(
            known,
            x_m=candidate.x_m,
            y_m=candidate.y_m,
            z_m=candidate.z_m,
            status=TargetStatus.SUSPECTED,
            orphaned=False,
        )
    else:
        serial = state.next_serial  # past the ids already known (a restarted companion
        # learns its own earlier targets from its teammates: T001-0001 may be taken)
        for _ in range(len(state.targets)):
            if book.find(state.targets, make_target_id(tick.config.drone_id, serial)) is None:
                break
            serial += 1
        record = TargetRecord(
            make_target_id(tick.config.drone_id, serial),
            candidate.x_m,
            candidate.y_m,
            candidate.z_m,
            TargetStatus.SUSPECTED,
            tick.config.drone_id,
        )
        state = replace(state, next_serial=serial + 1)
    state = replace(state, targets=book.upsert(state.targets, record))
    tick.alert(AlertKind.SUSPECTED, record, candidate.confidence)
    return state, record


def _start_inspection(state: MissionState, tick: _Tick, what: Candidate | TargetRecord) -> _Result:
    own = tick.inputs.own
    assert own is not None
    if isinstance(what, Candidate):
        state, record = _new_target(state, tick, what)
    else:
        record = replace(what, pending=False)
        state = replace(state, targets=book.upsert(state.targets, record))
    centre = (record.x_m, record.y_m, record.z_m)
    inspection = Inspection(
        record.target_id,
        centre,
        _patrol_altitude_m(tick.inputs.patrol, state, own),
        tick.t_s,
        math.atan2(own.y_m - centre[1], own.x_m - centre[0]),
    )
    state = replace(
        state, patrol_clock=_paused(state, tick.t_s), inspection=inspection, candidates=()
    )
    state = _enter(state, Phase.INSPECT, tick, f"target {record.target_id} in view")
    return _inspect(state, tick)


def _note_pending(state: MissionState, tick: _Tick) -> MissionState:
    """While busy, a new target seen for m frames is suspected and kept for later."""
    state, triggered = _follow_candidates(state, tick)
    if triggered is None:
        return state
    state, record = _new_target(state, tick, triggered)
    return replace(state, targets=book.upsert(state.targets, replace(record, pending=True)))


def _next_pending(state: MissionState, own: OwnState) -> TargetRecord | None:
    pending = [t for t in state.targets if t.pending and t.status is TargetStatus.SUSPECTED]
    return min(
        pending,
        key=lambda t: (math.hypot(t.x_m - own.x_m, t.y_m - own.y_m), t.target_id),
        default=None,
    )


def _resume_work(state: MissionState, tick: _Tick, reason: str) -> _Result:
    """After Phase 2 or 3: a pending target next, otherwise back to the patrol."""
    state = replace(state, inspection=None, identification=None)
    own = tick.inputs.own
    assert own is not None
    pending = _next_pending(state, own)
    if pending is not None:
        tick.log("mission", f"{reason}; next: pending {pending.target_id}")
        return _start_inspection(state, tick, pending)
    state = _enter(state, Phase.PATROL, tick, reason)
    return _patrol(state, tick)


def _inspect(state: MissionState, tick: _Tick) -> _Result:
    inputs, config = tick.inputs, tick.config
    own, inspection = inputs.own, state.inspection
    assert inspection is not None
    if own is None:
        return state, MissionOutput(Phase.INSPECT, None, inspection.centre, inspection.target_id)
    record = book.find(state.targets, inspection.target_id)
    if record is not None and record.status is TargetStatus.IDENTIFIED:
        return _resume_work(state, tick, f"{record.target_id} identified by a teammate")
    if record is not None and record.status is TargetStatus.CONFIRMED:
        radius_m = record.ring_radius_m or default_ring_radius_m(1, config.sigma_ca_m)
        state = _begin_identification(state, tick, record, radius_m, owner=False)
        return _identify(state, tick)
    state = _note_pending(state, tick)
    estimate = _estimate(inspection)
    if inputs.detections is not None:
        position = _own_xyz(own)
        if in_view(config.camera, position, pointing_at(position, estimate), estimate):
            match = min(
                (
                    d
                    for d in inputs.detections
                    if math.hypot(d.x_m - estimate[0], d.y_m - estimate[1])
                    <= config.association_radius_m
                ),
                key=lambda d: math.hypot(d.x_m - estimate[0], d.y_m - estimate[1]),
                default=None,
            )
            inspection = replace(
                inspection,
                views=inspection.views + 1,
                hits=inspection.hits + (match is not None),
                sum_x_m=inspection.sum_x_m + (match.x_m if match else 0.0),
                sum_y_m=inspection.sum_y_m + (match.y_m if match else 0.0),
            )
            state = replace(state, inspection=inspection)
    turned_rad = config.orbit_rate_rad_s * (tick.t_s - inspection.start_s)
    if turned_rad >= config.inspect_turn_rad:
        return _decide(state, tick, inspection)
    cx, cy, cz = inspection.centre
    reference = orbit_reference(
        cx,
        cy,
        inspection.altitude_m,
        config.orbit_radius_m,
        config.orbit_rate_rad_s,
        tick.t_s,
        inspection.start_s,
        inspection.phase0_rad,
    )
    objective = Objective.orbit(reference, Target(cx, cy, cz))
    return state, MissionOutput(Phase.INSPECT, objective, estimate, inspection.target_id)


def _estimate(inspection: Inspection) -> Vec3:
    if inspection.hits == 0:
        return inspection.centre
    return (
        inspection.sum_x_m / inspection.hits,
        inspection.sum_y_m / inspection.hits,
        inspection.centre[2],
    )


def _decide(state: MissionState, tick: _Tick, inspection: Inspection) -> _Result:
    """End of Phase 2: confirmed (Phase 3, teammates alerted) or dismissed (patrol resumes)."""
    config = tick.config
    record = book.find(state.targets, inspection.target_id)
    assert record is not None
    x_m, y_m, z_m = _estimate(inspection)
    ratio = inspection.hits / inspection.views if inspection.views else 0.0
    if inspection.views >= config.min_confirm_views and ratio >= config.confirm_ratio:
        radius_m = config.ring_radius_m or default_ring_radius_m(
            _expected_ring_size(tick, (x_m, y_m)), config.sigma_ca_m
        )
        record = replace(
            record,
            x_m=x_m,
            y_m=y_m,
            z_m=z_m,
            status=TargetStatus.CONFIRMED,
            ring_radius_m=radius_m,
        )
        state = replace(state, targets=book.upsert(state.targets, record))
        tick.alert(AlertKind.CONFIRMED, record, ratio, ring_radius_m=radius_m)
        state = _begin_identification(state, tick, record, radius_m, owner=True)
        return _identify(state, tick)
    record = replace(record, status=TargetStatus.DISMISSED, dismissed_by_me=True, pending=False)
    state = replace(state, targets=book.upsert(state.targets, record))
    tick.alert(AlertKind.DISMISSED, record, ratio)
    detail = f"{inspection.hits}/{inspection.views} views"
    return _resume_work(state, tick, f"{record.target_id} dismissed ({detail})")


def _expected_ring_size(tick: _Tick, target_xy: tuple[float, float]) -> int:
    """This drone and the patrolling teammates the alert will recruit."""
    recruits = sum(
        1
        for peer in tick.inputs.peers.values()
        if peer.phase is Phase.PATROL
        and math.hypot(peer.x_m - target_xy[0], peer.y_m - target_xy[1])
        <= tick.config.recruit_distance_m
    )
    return 1 + recruits


def _ring_members(state: MissionState, tick: _Tick, target_id: str) -> dict[int, Vec3]:
    """Fresh teammates on this target's ring (as their states say), and this drone."""
    members: dict[int, Vec3] = {}
    for drone_id, peer in tick.inputs.peers.items():
        if (
            peer.phase is Phase.IDENTIFY
            and peer.target_id is not None
            and book.canonical(state.targets, peer.target_id) == target_id
        ):
            members[drone_id] = (peer.x_m, peer.y_m, peer.z_m)
    own = tick.inputs.own
    assert own is not None
    members[tick.config.drone_id] = _own_xyz(own)
    return members


def ring_held(
    members: dict[int, Vec3],
    centre: Vec3,
    radius_m: float,
    config: MissionConfig,
) -> bool:
    """Every member on the ring, gaps equal within tolerance, every camera (aimed at the
    target) holding it in view: the target is seen "from all the ring's angles"."""
    bearings: list[float] = []
    for position in members.values():
        if abs(math.hypot(position[0] - centre[0], position[1] - centre[1]) - radius_m) > (
            config.ring_tolerance_m
        ):
            return False
        if not in_view(config.camera, position, pointing_at(position, centre), centre):
            return False
        bearings.append(math.atan2(position[1] - centre[1], position[0] - centre[0]))
    n = len(bearings)
    if n < 2:
        return n == 1
    bearings.sort()
    gaps = [b - a for a, b in itertools.pairwise(bearings)]
    gaps.append(2.0 * math.pi - (bearings[-1] - bearings[0]))
    return all(abs(g - 2.0 * math.pi / n) <= config.ring_gap_tolerance_rad for g in gaps)


def _identify(state: MissionState, tick: _Tick) -> _Result:
    inputs, config = tick.inputs, tick.config
    identification = state.identification
    assert identification is not None
    own = inputs.own
    if own is None:
        return state, MissionOutput(
            Phase.IDENTIFY, None, identification.centre, identification.target_id
        )
    record = book.find(state.targets, identification.target_id)
    assert record is not None
    if record.status is TargetStatus.IDENTIFIED:
        return _resume_work(state, tick, f"{record.target_id} identified")
    state = _note_pending(state, tick)
    if tick.t_s - identification.start_s > config.identify_timeout_s:
        record = replace(record, abandoned=True)
        state = replace(state, targets=book.upsert(state.targets, record))
        return _resume_work(state, tick, f"{record.target_id}: ring not held in time, given up")
    members = _ring_members(state, tick, identification.target_id)
    held = ring_held(members, identification.centre, identification.radius_m, config)
    held_since_s = identification.held_since_s
    if not held:
        held_since_s = None
    elif held_since_s is None:
        held_since_s = tick.t_s
        tick.log("ring", f"{record.target_id}: ring formed with {sorted(members)}")
    identification = replace(identification, held_since_s=held_since_s)
    authority = min(members) == config.drone_id  # the lowest id on the ring reports
    if held_since_s is not None and tick.t_s - held_since_s >= config.identify_hold_s and authority:
        record = replace(record, status=TargetStatus.IDENTIFIED)
        state = replace(state, targets=book.upsert(state.targets, record))
        tick.alert(AlertKind.IDENTIFIED, record, 1.0)
        return _resume_work(state, tick, f"{record.target_id} identified")
    if identification.owner and tick.t_s - identification.last_alert_s >= config.alert_repeat_s:
        tick.alert(AlertKind.CONFIRMED, record, 1.0, ring_radius_m=identification.radius_m)
        identification = replace(identification, last_alert_s=tick.t_s)
    state = replace(state, identification=identification)
    cx, cy, cz = identification.centre
    away_m = math.hypot(own.x_m - cx, own.y_m - cy)
    if away_m > identification.radius_m + 2.0 * config.sigma_ca_m:
        # Far from the ring: straight to its slot (the way was checked to lie inside the
        # keep-in), camera on the target: the point the controller's RING approach flies at
        # too (`ring_slot_xy`), so the handover to RING makes no swerve. The ring tasks alone
        # would spiral in, their tangential pull growing with the distance.
        bearings = [
            (drone_id, math.atan2(p[1] - cy, p[0] - cx))
            for drone_id, p in members.items()
            if drone_id != config.drone_id
        ]
        x_m, y_m = ring_slot_xy(
            Target(cx, cy, cz), identification.radius_m, config.drone_id, own.x_m, own.y_m,
            bearings,
        )
        facing_rad = math.atan2(cy - own.y_m, cx - own.x_m)
        objective = Objective.goto(x_m, y_m, identification.altitude_m, yaw_rad=facing_rad)
        return state, MissionOutput(
            Phase.IDENTIFY, objective, identification.centre, identification.target_id
        )
    ring = RingSpec(
        identification.radius_m,
        identification.altitude_m,
        member_ids=frozenset(members) - {config.drone_id},
    )
    objective = Objective.ring_around(Target(cx, cy, cz), ring)
    return state, MissionOutput(
        Phase.IDENTIFY, objective, identification.centre, identification.target_id
    )


def _return(state: MissionState, tick: _Tick) -> _Result:
    own = tick.inputs.own
    if own is None or state.home is None:
        return state, MissionOutput(Phase.RETURN, None)
    altitude_m = _patrol_altitude_m(tick.inputs.patrol, state, own)
    x_m, y_m, _ = state.home
    if math.hypot(own.x_m - x_m, own.y_m - y_m) <= tick.config.home_tolerance_m:
        tick.request(VehicleRequest.LAND)
        state = _enter(state, Phase.LAND, tick, "home")
        return _land(state, tick)
    return state, MissionOutput(Phase.RETURN, Objective.goto(x_m, y_m, altitude_m))


def _land(state: MissionState, tick: _Tick) -> _Result:
    if not tick.inputs.vehicle.airborne and tick.t_s > state.since_s:
        phase = _grounded(state)
        state = _enter(state, phase, tick, "on the ground")
        return state, MissionOutput(phase, None, patrol_time_s=_tau_paused(state))
    return state, MissionOutput(Phase.LAND, None)


def _tau_paused(state: MissionState) -> float | None:
    return state.patrol_clock.tau_paused_s if state.patrol_clock is not None else None


def _await_swap(state: MissionState, tick: _Tick) -> _Result:
    """On the ground after an energy return: resumes on the operator's RESUME only (a person
    has just swapped the battery next to the propellers), and only with a fresh battery."""
    inputs, config = tick.inputs, tick.config
    tau_s = _tau_paused(state)
    idle = MissionOutput(Phase.AWAIT_SWAP, None, patrol_time_s=tau_s)
    if not tick.resume:
        return state, idle
    battery = inputs.battery_frac
    why = None
    if not (inputs.vehicle.link_ok and inputs.vehicle.ready):
        why = "vehicle not ready"
    elif inputs.vehicle.airborne:
        why = "vehicle not on the ground"
    elif inputs.own is None or inputs.patrol is None:
        why = "no position or no plan"
    elif battery is None or battery < config.resume_battery_frac:
        shown = "unknown" if battery is None else f"{100 * battery:.0f} %"
        why = f"battery {shown}, resume needs {100 * config.resume_battery_frac:.0f} %"
    if why is not None:
        tick.log("resume", f"resume refused: {why}")
        return state, idle
    assert inputs.own is not None and inputs.patrol is not None
    clock = state.patrol_clock or PatrolClock(inputs.patrol.start_time_s)
    state = replace(
        state, home=_own_xyz(inputs.own), patrol_clock=clock.pause(tick.t_s),
        swap_after_landing=False,
    )
    reason = f"operator resume, battery {100 * (battery or 0.0):.0f} %: patrol from tau = " \
        f"{clock.tau_paused_s:.1f} s"
    state = _enter(state, Phase.TAKEOFF, tick, reason)
    return _takeoff(state, tick)


def _landed(state: MissionState, tick: _Tick) -> _Result:
    return state, MissionOutput(Phase.LANDED, None)


def _link_lost(state: MissionState, tick: _Tick) -> _Result:
    inputs, config = tick.inputs, tick.config
    idle = MissionOutput(Phase.LINK_LOST, None)
    if not inputs.vehicle.link_ok or state.link_lost_s is None:
        return state, idle
    before = state.before_link_loss or MissionState(phase=Phase.RETURN, home=state.home)
    out_s = tick.t_s - state.link_lost_s
    restored = replace(before, targets=state.targets, link_lost_s=None, before_link_loss=None)
    if not inputs.vehicle.airborne:
        phase = Phase.WAIT if before.phase is Phase.TAKEOFF else _grounded(restored)
        return _enter(restored, phase, tick, f"link back after {out_s:.1f} s, on the ground"), (
            MissionOutput(phase, None)
        )
    if state.held_command is CommandKind.ABORT:
        tick.request(VehicleRequest.LAND)
        return _land(_enter(restored, Phase.LAND, tick, "operator abort (while link lost)"), tick)
    if state.held_command is CommandKind.RETURN:
        return _return(_go_home(restored, tick, "operator return (while link lost)"), tick)
    if out_s > config.link_resume_s:
        state = _go_home(restored, tick, f"link back after {out_s:.1f} s: too long, returning")
        return _return(state, tick)
    if restored.inspection is not None:  # the orbit starts again from where the drone is
        own = inputs.own
        phase0 = restored.inspection.phase0_rad
        if own is not None:
            c = restored.inspection.centre
            phase0 = math.atan2(own.y_m - c[1], own.x_m - c[0])
        restored = replace(
            restored,
            inspection=replace(
                restored.inspection,
                start_s=tick.t_s,
                phase0_rad=phase0,
                views=0,
                hits=0,
                sum_x_m=0.0,
                sum_y_m=0.0,
            ),
        )
    if restored.identification is not None:
        restored = replace(
            restored,
            identification=replace(
                restored.identification,
                held_since_s=None,
                start_s=restored.identification.start_s + out_s,
            ),
        )
    phase = before.phase
    state = replace(restored, phase=Phase.LINK_LOST)  # so that _enter logs the way back
    state = _enter(state, phase, tick, f"link back after {out_s:.1f} s")
    return _PHASES[phase](state, tick)


_PHASES: dict[Phase, Callable[[MissionState, _Tick], _Result]] = {
    Phase.WAIT: _wait,
    Phase.TAKEOFF: _takeoff,
    Phase.PATROL: _patrol,
    Phase.INSPECT: _inspect,
    Phase.IDENTIFY: _identify,
    Phase.RETURN: _return,
    Phase.LAND: _land,
    Phase.LANDED: _landed,
    Phase.AWAIT_SWAP: _await_swap,
    Phase.LINK_LOST: _link_lost,
}
