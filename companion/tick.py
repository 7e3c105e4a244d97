"""One control tick, without I/O: vehicle state and drained comms in, one command out.

    ticker = Ticker(plan, config, detector)
    out = ticker.step(TickInputs(...))       # once per tick, on the vehicle's clock
    out.command                              # VelocityEnu to stream, or None (nothing streams)
    out.alerts, out.take_control, out.land   # for the agent to carry out
    out.record, out.events                   # typed flight-log records
    ticker.took_control(ok)                  # when the agent's take-control request finished

In order: the flight plan is built once the vehicle reports its home (`companion.flightplan`: a
home that does not fit the plan refuses the flight, `out.refused`), the mission machine steps,
the ownership policy (`companion.ownership`) says whether the vehicle is ours, the controller
computes the command from one immutable snapshot, and the simulated camera looks. The parts keep
their own memory (the controller's hysteresis, the detector's random stream); the ticker holds
the mission and ownership states between ticks. It never raises on bad input: the parts drop and
count it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from companion.config import AgentConfig
from companion.control import Controller, ControllerParams, ControlOutput, Neighbour, OwnState
from companion.control import Snapshot as ControlSnapshot
from companion.energy import BatteryReading, EnergyConfig, EnergyState, drain_frac_per_s
from companion.energy import update as energy_update
from companion.flightplan import FlightPlan, HomeRefused, VehicleHome, mission_config
from companion.flightplan import keep_in_area as plan_keep_in
from companion.mission.machine import restored
from companion.mission.machine import step as mission_step
from companion.mission.types import (
    LogEvent,
    MissionConfig,
    MissionInputs,
    MissionOutput,
    MissionState,
    PhaseChange,
    PublishAlert,
    RequestVehicle,
    VehicleRequest,
    VehicleStatus,
)
from companion.motion import VelocityEnu
from companion.ownership import (
    OwnershipConfig,
    OwnershipInputs,
    OwnershipState,
    in_control,
    released,
    took_control,
)
from companion.ownership import step as ownership_step
from companion.perception.camera import CameraPointing, pointing_along_travel, pointing_at
from companion.perception.detector import CameraFrame, Detection, Detector
from companion.progress import Progress, ProgressStatus
from companion.vehicle.autopilot import strategy_for
from companion.vehicle.telemetry import VehicleState
from swarmcore.logrecords import EventRecord, TickRecord
from swarmcore.plan import Plan, drone_digest
from swarmcore.wire import (
    MAX_POSE_AGE_S,
    CommandKind,
    ControlHolder,
    DroneState,
    DroneStatus,
    MissionCommand,
    MissionStart,
    PatrolProgress,
    Phase,
    TargetAlert,
)

logger = logging.getLogger(__name__)


class NoDetector:
    """For a drone without a camera pipeline: sees nothing."""

    def detect(self, frame: CameraFrame) -> list[Detection]:
        return []


@dataclass(frozen=True, slots=True)
class TickInputs:
    """One tick's view of the world, gathered by the agent."""

    t_s: float  # vehicle clock
    vehicle: VehicleState
    link_ok: bool
    ready: bool
    stream_gap_s: float  # the longest setpoint gap of the last seconds, ongoing included (inf:
    # none sent yet): SetpointStreamer.longest_gap_s
    peers: Mapping[int, DroneState] = field(default_factory=dict)  # fresh teammates
    peer_ages_s: Mapping[int, float] = field(default_factory=dict)
    lost: tuple[int, ...] = ()  # teammates vanished, stale or pose-less since the last tick
    alerts: tuple[TargetAlert, ...] = ()
    commands: tuple[MissionStart | MissionCommand, ...] = ()
    wall_unix_s: float | None = None


@dataclass(frozen=True, slots=True)
class TickOutput:
    phase: Phase
    holder: ControlHolder
    command: VelocityEnu | None = None  # to stream now; None: nothing streams
    alerts: tuple[TargetAlert, ...] = ()
    take_control: bool = False
    land: bool = False
    refused: str | None = None  # the vehicle's home does not fit the plan: fly nothing
    record: TickRecord | None = None
    events: tuple[EventRecord, ...] = ()


class Ticker:
    """The companion's tick, from plan and configuration; no I/O."""

    def __init__(self, plan: Plan, config: AgentConfig, detector: Detector | None = None) -> None:
        self.plan = plan
        self.config = config
        self.sysid = config.sysid
        self.entry = plan.drone(config.sysid)  # PlanError if this drone has no entry
        # The configuration's mission overrides are checked now, before any vehicle is reached.
        self.mission_config: MissionConfig = mission_config(config, plan, plan_keep_in(plan))
        if self.entry.patrol_window_s is not None and self.mission_config.coverage_end_s is None:
            self.mission_config = dataclasses.replace(
                self.mission_config, coverage_end_s=self.entry.patrol_window_s[1]
            )
        if self.entry.sorties and not self.mission_config.sortie_ends_s:
            self.mission_config = dataclasses.replace(
                self.mission_config,
                sortie_ends_s=tuple(s.patrol_to_s for s in self.entry.sorties[:-1]),
            )
        self.controller = Controller(ControllerParams(sigma_ca_m=plan.parameters.sigma_ca_m))
        self.detector: Detector = detector or NoDetector()
        self.ownership_config = OwnershipConfig(
            max_retakes=config.max_control_retakes, retake_window_s=config.control_retake_window_s
        )
        self.flight: FlightPlan | None = None
        self.mission = MissionState()
        self.digest = drone_digest(plan, config.sysid)
        self.energy_config = EnergyConfig(capacity_mah=config.battery_capacity_mah)
        self.energy = EnergyState()
        self._battery_t_s = -math.inf
        self._t_s = 0.0
        self.ownership = OwnershipState()
        self.last_output: MissionOutput | None = None
        self._last_frame_s = -math.inf
        self._pending: tuple[Detection, ...] | None = None
        self.counters: dict[str, int] = {
            "ticks": 0, "setpoints": 0, "detections": 0, "alerts_in": 0, "alerts_out": 0,
            "take_control_requests": 0,
        }

    # -- results of the agent's requests -------------------------------------------------------
    def took_control(self, ok: bool) -> None:
        self.ownership = took_control(self.ownership, ok)

    @property
    def holder(self) -> ControlHolder:
        return self.ownership.holder

    # -- the patrol's progress (kept on disk by the agent, companion.progress) ----------------
    def restore(self, progress: Progress) -> bool:
        """Start in the waiting state at the progress's tau, if it is this flight's and not
        finished; False (nothing changed) otherwise."""
        if (progress.mission_id, progress.digest, progress.drone_id) != (
            self.plan.mission_id, self.digest, self.sysid
        ) or progress.status is ProgressStatus.FINISHED:
            return False
        reason = f"restarted with the patrol's progress: tau = {progress.tau_s:.1f} s"
        self.mission = restored(progress.tau_s, reason)
        return True

    def progress(self, wall_s: float = 0.0) -> Progress | None:
        """Where the patrol is; None until it has begun (tau past the trajectory's start)."""
        clock = self.mission.patrol_clock
        if clock is None:
            return None
        tau_s = clock.tau_s(self._t_s)
        if tau_s <= self.entry.trajectory.start_time_s and not self.mission.patrol_done:
            return None
        if self.mission.patrol_done:
            status = ProgressStatus.FINISHED
        elif self.mission.phase is Phase.AWAIT_SWAP:
            status = ProgressStatus.AWAIT_SWAP
        else:
            status = ProgressStatus.FLYING
        return Progress(self.plan.mission_id, self.digest, self.sysid, status, tau_s,
                        self.entry.trajectory.end_time_s, wall_s)

    def _drain(self, v: VehicleState) -> float | None:
        """The measured drain (share of a full pack per second), from each new battery reading."""
        if v.battery_time_s != self._battery_t_s and math.isfinite(v.battery_time_s):
            self._battery_t_s = v.battery_time_s
            reading = BatteryReading(v.battery_time_s, v.battery_remaining_frac,
                                     v.battery_current_a, v.battery_consumed_mah)
            self.energy = energy_update(self.energy, reading, self.energy_config)
        return drain_frac_per_s(self.energy, self.energy_config)

    # -- the tick -----------------------------------------------------------------------------
    def step(self, inputs: TickInputs) -> TickOutput:
        started_s = time.perf_counter()
        self.counters["ticks"] += 1
        t_s, v = inputs.t_s, inputs.vehicle
        self._t_s = t_s
        events: list[EventRecord] = []
        refused = self._build_flight(v, events, t_s)
        if refused is not None:
            return TickOutput(self.mission.phase, self.holder, refused=refused,
                              events=tuple(events))
        own = None
        if v.position_valid:
            own = OwnState(v.x_m, v.y_m, v.z_m, v.yaw_rad, v.vx_m_s, v.vy_m_s, v.vz_m_s)
        self.counters["alerts_in"] += len(inputs.alerts)
        resume = any(
            isinstance(c, MissionCommand) and c.kind is CommandKind.RESUME for c in inputs.commands
        )
        flight = self.flight
        mission_in = MissionInputs(
            t_s=t_s,
            own=own,
            battery_frac=v.battery_remaining_frac,
            drain_frac_per_s=self._drain(v),
            vehicle=VehicleStatus(
                link_ok=inputs.link_ok,
                ready=inputs.ready,
                airborne=v.in_air,
                in_control=in_control(self.ownership, v.mode),
            ),
            patrol=flight.trajectory if flight is not None else None,
            peers=inputs.peers,
            detections=self._pending,
            alerts=inputs.alerts,
            commands=inputs.commands,
            lost_teammates=inputs.lost,
            wall_unix_s=inputs.wall_unix_s,
        )
        self.mission, output = mission_step(self.mission, mission_in, self.mission_config)
        self.last_output = output
        alerts, land = self._actions(t_s, output.actions, events)

        self.ownership, owner = ownership_step(
            self.ownership,
            OwnershipInputs(
                t_s=t_s,
                link_ok=inputs.link_ok,
                mode=v.mode,
                airborne=v.in_air,
                stream_gap_s=inputs.stream_gap_s,
                wants_control=output.objective is not None and not land,
                stall_hold_gap_s=None if v.autopilot is None
                else strategy_for(v.autopilot).stall_hold_gap_s,
                resume=resume,
            ),
            self.ownership_config,
        )
        if owner.event is not None:
            logger.warning("control: %s", owner.event)
            events.append(EventRecord(t_s=t_s, what="control", detail=owner.event,
                                      takeover=owner.holder is ControlHolder.PILOT))
        if owner.request_take_control:
            self.counters["take_control_requests"] += 1

        control: ControlOutput | None = None
        command: VelocityEnu | None = None
        if own is not None and output.objective is not None and owner.in_control and flight:
            neighbours = tuple(
                Neighbour(p.sender, p.x_m, p.y_m, p.z_m, p.vx_m_s, p.vy_m_s, p.vz_m_s)
                for p in inputs.peers.values()
            )
            control = self.controller.step(
                ControlSnapshot(t_s, self.sysid, own, output.objective, neighbours, flight.fence,
                                self.config.envelope)
            )
            command = control.command
            self.counters["setpoints"] += 1

        pointing = self._camera(own, output)
        self._pending = self._look(t_s, own, pointing)
        record = self._record(inputs, own, output, control, command, pointing, owner.holder,
                              compute_ms=(time.perf_counter() - started_s) * 1e3)
        return TickOutput(
            phase=output.phase,
            holder=owner.holder,
            command=command,
            alerts=alerts,
            take_control=owner.request_take_control,
            land=land,
            record=record,
            events=tuple(events),
        )

    def _build_flight(self, v: VehicleState, events: list[EventRecord], t_s: float) -> str | None:
        """Once the vehicle reports its home: this drone's flight plan, or why it cannot fly."""
        if self.flight is not None or v.home is None:
            return None
        datum = v.alt_m - v.relative_alt_m if v.position_valid else None
        try:
            self.flight = FlightPlan.build(self.plan, self.config, VehicleHome(v.home, datum))
        except HomeRefused as exc:
            events.append(EventRecord(t_s=t_s, what="home_refused", detail=str(exc)))
            return str(exc)
        detail = (f"home {v.home.alt_m:.1f} m above sea level: z = {self.flight.home_z_m:+.1f} m "
                  f"in the mission frame; patrol {self.plan.parameters.altitude_m:g} m above it")
        logger.info("%s", detail)
        events.append(EventRecord(t_s=t_s, what="datum", detail=detail))
        return None

    def _actions(
        self, t_s: float, actions: Iterable[object], events: list[EventRecord]
    ) -> tuple[tuple[TargetAlert, ...], bool]:
        alerts: list[TargetAlert] = []
        land = False
        for action in actions:
            if isinstance(action, PublishAlert):
                alerts.append(action.alert)
                self.counters["alerts_out"] += 1
                events.append(EventRecord(t_s=t_s, what="alert_out",
                                          detail=action.alert.model_dump(mode="json")))
            elif isinstance(action, RequestVehicle) and action.request is VehicleRequest.LAND:
                land = True
                self.ownership = released(self.ownership)  # our own LAND is no takeover
            elif isinstance(action, PhaseChange):
                events.append(EventRecord(t_s=t_s, what="phase_change", detail=action.phase.value,
                                          previous=action.previous.value, reason=action.reason))
            elif isinstance(action, LogEvent):
                logger.info("%s: %s", action.kind, action.detail)
                events.append(EventRecord(t_s=t_s, what=action.kind, detail=action.detail))
        return tuple(alerts), land

    def _camera(self, own: OwnState | None, output: MissionOutput) -> CameraPointing | None:
        if own is None:
            return None
        if output.camera_target is not None:
            return pointing_at((own.x_m, own.y_m, own.z_m), output.camera_target)
        return pointing_along_travel(self.mission_config.camera, own.yaw_rad, own.vx_m_s,
                                     own.vy_m_s)

    def _look(
        self, t_s: float, own: OwnState | None, pointing: CameraPointing | None
    ) -> tuple[Detection, ...] | None:
        """A camera frame at the detector's frame rate (None between frames), airborne only."""
        period_s = 1.0 / self.mission_config.frame_rate_hz
        if own is None or pointing is None or t_s - self._last_frame_s < period_s * 0.999:
            return None
        if self.mission.phase not in (Phase.PATROL, Phase.INSPECT, Phase.IDENTIFY):
            return None
        self._last_frame_s = t_s
        frame = CameraFrame(t_s, (own.x_m, own.y_m, own.z_m), pointing, self.mission_config.camera)
        try:
            found = tuple(self.detector.detect(frame))
        except Exception:  # a detector bug must not stop the control loop
            logger.exception("detector failed; frame skipped")
            return ()
        self.counters["detections"] += len(found)
        return found

    def _record(
        self,
        inputs: TickInputs,
        own: OwnState | None,
        output: MissionOutput,
        control: ControlOutput | None,
        command: VelocityEnu | None,
        pointing: CameraPointing | None,
        holder: ControlHolder,
        compute_ms: float,
    ) -> TickRecord:
        tasks = None
        if control is not None:
            tasks = [[t.name, list(t.error)] for t in control.diagnostics.tasks]
        return TickRecord(
            t_s=inputs.t_s,
            phase=output.phase.value,
            patrol_t_s=output.patrol_time_s,
            pose=None if own is None else [own.x_m, own.y_m, own.z_m, own.yaw_rad],
            vel=None if own is None else [own.vx_m_s, own.vy_m_s, own.vz_m_s],
            command=None if command is None else list(command.as_tuple()),
            mode=output.objective.mode.name if output.objective is not None else None,
            tasks=tasks,
            target=output.target_id,
            neighbours=[
                [p.sender, p.x_m, p.y_m, p.z_m, inputs.peer_ages_s.get(p.sender)]
                for p in inputs.peers.values()
            ],
            camera=None if pointing is None else [pointing.yaw_rad, pointing.pitch_rad],
            detections=None
            if self._pending is None
            else [[d.x_m, d.y_m, d.confidence] for d in self._pending],
            battery=inputs.vehicle.battery_remaining_frac,
            compute_ms=round(compute_ms, 3),
            extra={
                "control": holder.value,
                "gimbal_pitch": None if control is None else control.gimbal_pitch_rad,
            },
        )

    # -- what the drone tells its teammates ---------------------------------------------------
    def wire_state(
        self, v: VehicleState, link_ok: bool, now_s: float
    ) -> DroneState | DroneStatus:
        """This drone's state for the bus: its pose only while it is fresh (no ghosts)."""
        output = self.last_output
        battery = v.battery_remaining_frac
        battery = None if battery is None else min(1.0, max(0.0, battery))
        target_id = output.target_id if output is not None else None
        pose_age_s = now_s - v.position_time_s
        phase = self.mission.phase
        progress = self.progress()
        patrol = None if progress is None else PatrolProgress(
            tau_s=progress.tau_s, end_s=progress.end_s,
            done=progress.status is ProgressStatus.FINISHED,
        )
        if link_ok and v.position_valid and 0.0 <= pose_age_s <= MAX_POSE_AGE_S:
            return DroneState(
                sender=self.sysid, t_s=0.0, x_m=v.x_m, y_m=v.y_m, z_m=v.z_m, yaw_rad=v.yaw_rad,
                vx_m_s=v.vx_m_s, vy_m_s=v.vy_m_s, vz_m_s=v.vz_m_s, phase=phase,
                battery_frac=1.0 if battery is None else battery, target_id=target_id,
                pose_age_s=max(0.0, pose_age_s), control=self.holder, patrol=patrol,
            )
        reason = "vehicle link lost" if not link_ok else "no fresh position"
        return DroneStatus(
            sender=self.sysid, t_s=0.0, phase=Phase.LINK_LOST if not link_ok else phase,
            battery_frac=battery, target_id=target_id, control=self.holder, reason=reason,
            patrol=patrol,
        )
