"""One drone's agent: wires the vehicle adapter, the swarm comms, the detector, the mission state
machine and the NSB controller. The logic lives in those modules; this one only connects them.

    async with asyncio.TaskGroup():
        vehicle    receive / heartbeat / link watch / setpoint streamer  (companion.vehicle)
        comms      teammates' states, alerts, commands; own state out   (companion.comms)
        executor   vehicle requests of the mission (take control, land) (here, one at a time)
        control    the tick: telemetry -> mission step -> controller -> setpoint, flight log

Time is the vehicle's (`VehicleClock`, from its time_boot_ms), so the agent follows a simulated
vehicle run faster than real time without being told. The control tick is the only source of
setpoints; if it stalls, the streamer stops and the autopilot's own failsafe acts.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from shapely.geometry import MultiPoint, Polygon
from shapely.ops import unary_union

from companion.comms.drone_comms import DroneComms, PeerEventKind
from companion.config import AgentConfig
from companion.control import (
    Controller,
    ControllerParams,
    ControlOutput,
    Geofence,
    Neighbour,
    OwnState,
    PolygonArea,
    Snapshot,
)
from companion.flightlog import FlightLog
from companion.mission.machine import step as mission_step
from companion.mission.types import (
    LogEvent,
    MissionConfig,
    MissionInputs,
    MissionOutput,
    MissionState,
    PublishAlert,
    RequestVehicle,
    VehicleRequest,
    VehicleStatus,
)
from companion.perception.camera import CameraPointing, pointing_along_travel, pointing_at
from companion.perception.detector import (
    CameraFrame,
    Detection,
    DetectionScenario,
    Detector,
    SimulatedDetector,
)
from companion.vehicle import LinkState, VehicleAdapter, VehicleConfig, VelocityEnu
from companion.vehicle.autopilot import Autopilot, FlightMode
from swarmcore.bus import Bus
from swarmcore.errors import ConfigError, SwarmError
from swarmcore.logsetup import RateLimitedLog
from swarmcore.plan import Plan, drone_digest
from swarmcore.wire import DroneState, Keys, Phase

logger = logging.getLogger(__name__)

KEEP_IN_MARGIN_M = 20.0
"""The keep-in polygon is the convex hull of the whole area and the start points, this much wider:
teammates cross each other's regions to reach a ring, and drones launch from the edge."""


class _Finished(Exception):
    """Raised inside the agent's TaskGroup when the mission is over, to stop its tasks."""


class NoDetector:
    """For a drone without a camera pipeline: sees nothing."""

    def detect(self, frame: CameraFrame) -> list[Detection]:
        return []


def keep_in_area(plan: Plan) -> PolygonArea:
    """The swarm's operating polygon: hull of every region and start point, widened."""
    shapes: list[Any] = [poly.as_shapely() for d in plan.drones.values() for poly in d.region]
    shapes.append(MultiPoint([tuple(d.start_m) for d in plan.drones.values()]))
    hull = unary_union(shapes).convex_hull.buffer(KEEP_IN_MARGIN_M, join_style="mitre")
    assert isinstance(hull, Polygon)
    return PolygonArea.from_shapely(Polygon(hull.exterior.coords))


def geofence_for(plan: Plan, sysid: int, keep_in: PolygonArea) -> Geofence:
    entry = plan.drone(sysid)
    no_fly = tuple(PolygonArea.from_shapely(Polygon(poly.exterior)) for poly in entry.no_fly)
    low_m, high_m = entry.altitude_band_m
    return Geofence(keep_in=keep_in, no_fly=no_fly, z_min_m=low_m, z_max_m=high_m)


def mission_config(config: AgentConfig, plan: Plan, keep_in: PolygonArea) -> MissionConfig:
    """The plan's mission parameters, then the configuration's `mission:` overrides."""
    known = {f.name for f in dataclasses.fields(MissionConfig)} - {"drone_id", "camera", "keep_in"}
    unknown = sorted(set(config.mission) - known)
    if unknown:
        raise ConfigError(f"unknown mission parameter(s) {unknown}; known: {sorted(known)}")
    try:
        return MissionConfig.from_plan(
            plan.parameters,
            config.sysid,
            keep_in=keep_in,
            wait_for_start=config.wait_for_start,
            **config.mission,
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad mission parameter: {exc}") from None


@dataclass
class AgentCounters:
    ticks: int = 0
    late_ticks: int = 0
    setpoints: int = 0
    request_failures: int = 0
    control_retakes: int = 0
    detections: int = 0
    alerts_out: int = 0
    alerts_in: int = 0
    phases: list[str] = field(default_factory=list)


class Agent:
    """One drone's agent, built from its configuration and its plan."""

    def __init__(self, config: AgentConfig, plan: Plan) -> None:
        self.config = config
        self.plan = plan
        self.sysid = config.sysid
        self.entry = plan.drone(config.sysid)  # PlanError if this drone has no entry
        params = plan.parameters
        keep_in = keep_in_area(plan)
        self.fence = geofence_for(plan, self.sysid, keep_in)
        self.mission_config = mission_config(config, plan, keep_in)
        self.controller = Controller(ControllerParams(sigma_ca_m=params.sigma_ca_m))
        self.detector: Detector = NoDetector()
        if config.scenario is not None:
            scenario = DetectionScenario.from_file(config.scenario)
            seed = config.detector_seed if config.detector_seed is not None else self.sysid
            self.detector = SimulatedDetector(scenario, seed=seed)
        self.state = MissionState()
        self.output: MissionOutput | None = None
        self.counters = AgentCounters()
        self.granted = False  # the autopilot is in OFFBOARD / GUIDED under our setpoints
        self._requests: asyncio.Queue[VehicleRequest] = asyncio.Queue(maxsize=8)
        self._busy: set[VehicleRequest] = set()
        self._retakes_s: list[float] = []
        self._waiting_log = RateLimitedLog(logger, period_s=10.0)
        self._next_retake_s = -math.inf
        self.ever_granted = False  # the mission has had the vehicle under its setpoints
        self._take_control_failed = False  # the last take-control request failed
        self.overridden = False  # a pilot (or another system) took the vehicle: never fought
        self._last_frame_s = -math.inf
        self._pending_detections: tuple[Detection, ...] | None = None
        self.log = FlightLog(config.log_dir / f"drone{self.sysid}.jsonl")
        self.vehicle = VehicleAdapter(
            VehicleConfig(
                link=config.link,
                origin=plan.origin.to_geopoint(),
                vehicle_system_id=self.sysid,
                signing_key=config.signing_key(),
                tlog_path=config.log_dir / f"drone{self.sysid}.tlog",
                setpoint_rate_hz=config.control_rate_hz,
                envelope=config.envelope,
            )
        )
        self.comms: DroneComms | None = None

    # ------------------------------------------------------------------ run
    async def run(self) -> str:
        """Fly the mission; returns why it ended ("landed", or a failure's text)."""
        self.log.write(
            "start",
            sysid=self.sysid,
            mission_id=self.plan.mission_id,
            origin=self.plan.origin.model_dump(),
            digest=drone_digest(self.plan, self.sysid),
            config=self.config.model_dump(mode="json"),
        )
        reason = "stopped"
        try:
            async with contextlib.AsyncExitStack() as stack:
                await stack.enter_async_context(self.vehicle)
                bus = await stack.enter_async_context(Bus.open(self.config.bus))
                self.comms = DroneComms(
                    bus,
                    Keys(self.plan.mission_id),
                    self.sysid,
                    self.vehicle.clock,
                    stale_after_s=self.config.peer_stale_after_s,
                    state_rate_hz=self.config.state_rate_hz,
                )
                reason = await self._run_tasks(self.comms)
        finally:
            self.log.write(
                "end",
                t_s=self.vehicle.clock.now_s(),
                reason=reason,
                counters=self.counters.__dict__,
                comms_drops=self._drops(),
            )
            self.log.close()
        return reason

    async def _run_tasks(self, comms: DroneComms) -> str:
        reason = "stopped"
        try:
            async with asyncio.TaskGroup() as tg:
                self.vehicle.start_tasks(tg)
                tg.create_task(comms.run(), name="comms")
                tg.create_task(comms.run_state_publisher(self._wire_state), name="state-out")
                tg.create_task(self._executor(), name="vehicle-requests")
                reason = await self._control_loop(comms)
                raise _Finished  # cancels every task of the group
        except* _Finished:
            pass
        return reason

    def _drops(self) -> dict[str, int]:
        return dict(self.comms.drops) if self.comms is not None else {}

    # ------------------------------------------------------------------ the tick
    async def _control_loop(self, comms: DroneComms) -> str:
        clock = self.vehicle.clock
        period_s = 1.0 / self.config.control_rate_hz
        next_s = clock.now_s()
        while True:
            now_s = clock.now_s()
            self.tick(now_s, comms)
            if self.state.phase is Phase.LANDED and self.config.exit_when_landed:
                await self._finish_landed()
                return "landed"
            if (
                self.state.phase is Phase.LINK_LOST
                and now_s - self.state.since_s > self.config.link_lost_exit_s
            ):
                logger.error(
                    "no vehicle link for %.0f s: giving up (the autopilot's failsafe has it)",
                    now_s - self.state.since_s,
                )
                return "vehicle link lost"
            next_s += period_s
            now_s = clock.now_s()
            if next_s < now_s:
                self.counters.late_ticks += 1
                next_s = now_s  # late: no burst to catch up
            await clock.sleep(next_s - now_s)

    def tick(self, t_s: float, comms: DroneComms) -> None:
        """One control tick: never raises on bad input (the parts drop and count it)."""
        started_s = time.perf_counter()
        self.counters.ticks += 1
        vstate = self.vehicle.state()
        own = None
        if vstate.position_valid:
            own = OwnState(
                vstate.x_m,
                vstate.y_m,
                vstate.z_m,
                vstate.yaw_rad,
                vstate.vx_m_s,
                vstate.vy_m_s,
                vstate.vz_m_s,
            )
        peers = comms.peers()
        lost = tuple(
            e.drone_id
            for e in comms.drain_peer_events()
            if e.kind in (PeerEventKind.VANISHED, PeerEventKind.STALE)
        )
        alerts = tuple(comms.drain_alerts())
        self.counters.alerts_in += len(alerts)
        readiness = self.vehicle.readiness()
        if self.state.phase is Phase.WAIT and not readiness.ready:
            self._waiting_log.warning(
                "not-ready", time.monotonic(), "waiting for the vehicle: %s", readiness
            )
        inputs = MissionInputs(
            t_s=t_s,
            own=own,
            battery_frac=vstate.battery_remaining_frac,
            vehicle=VehicleStatus(
                link_ok=self.vehicle.link_state is LinkState.CONNECTED,
                ready=readiness.ready,
                airborne=vstate.in_air,
                in_control=self.granted and vstate.mode is FlightMode.OFFBOARD,
            ),
            patrol=self.entry.trajectory,
            peers=peers,
            detections=self._pending_detections,
            alerts=alerts,
            commands=tuple(comms.drain_commands()),
            lost_teammates=lost,
            wall_unix_s=time.time(),
        )
        previous_phase = self.state.phase
        self.state, output = mission_step(self.state, inputs, self.mission_config)
        self.output = output
        if output.phase is not previous_phase:
            self.counters.phases.append(output.phase.value)
            self.log.write(
                "event",
                t_s=t_s,
                what="phase_change",
                detail=output.phase.value,
                previous=previous_phase.value,
                reason=self.state.reason,
            )
        self._act(t_s, output.actions, comms)
        self._watch_control(t_s, vstate.mode, vstate.in_air, output)

        control: ControlOutput | None = None
        sent: VelocityEnu | None = None
        if own is not None and output.objective is not None and self.granted:
            neighbours = tuple(
                Neighbour(p.sender, p.x_m, p.y_m, p.z_m, p.vx_m_s, p.vy_m_s, p.vz_m_s)
                for p in peers.values()
            )
            control = self.controller.step(
                Snapshot(
                    t_s,
                    self.sysid,
                    own,
                    output.objective,
                    neighbours,
                    self.fence,
                    self.config.envelope,
                )
            )
            c = control.command
            sent = self.vehicle.submit(c)
            self.counters.setpoints += 1

        pointing = self._camera(own, output)
        self._pending_detections = self._look(t_s, own, pointing)
        self._log_tick(
            t_s,
            own,
            vstate.battery_remaining_frac,
            output,
            control,
            sent,
            peers,
            pointing,
            compute_ms=(time.perf_counter() - started_s) * 1e3,
        )

    def _camera(self, own: OwnState | None, output: MissionOutput) -> CameraPointing | None:
        if own is None:
            return None
        position = (own.x_m, own.y_m, own.z_m)
        if output.camera_target is not None:
            return pointing_at(position, output.camera_target)
        return pointing_along_travel(
            self.mission_config.camera, own.yaw_rad, own.vx_m_s, own.vy_m_s
        )

    def _look(
        self, t_s: float, own: OwnState | None, pointing: CameraPointing | None
    ) -> tuple[Detection, ...] | None:
        """A camera frame at the detector's frame rate (None between frames), airborne only."""
        period_s = 1.0 / self.mission_config.frame_rate_hz
        if own is None or pointing is None or t_s - self._last_frame_s < period_s * 0.999:
            return None
        if self.state.phase not in (Phase.PATROL, Phase.INSPECT, Phase.IDENTIFY):
            return None
        self._last_frame_s = t_s
        frame = CameraFrame(t_s, (own.x_m, own.y_m, own.z_m), pointing, self.mission_config.camera)
        try:
            found = tuple(self.detector.detect(frame))
        except Exception:  # a detector bug must not stop the control loop
            logger.exception("detector failed; frame skipped")
            return ()
        self.counters.detections += len(found)
        return found

    def _act(self, t_s: float, actions: Iterable[object], comms: DroneComms) -> None:
        for action in actions:
            if isinstance(action, PublishAlert):
                try:
                    comms.publish_alert(action.alert)
                    self.counters.alerts_out += 1
                except SwarmError as exc:
                    logger.warning("alert not published: %s", exc)
                self.log.write(
                    "event", t_s=t_s, what="alert_out", detail=action.alert.model_dump(mode="json")
                )
            elif isinstance(action, RequestVehicle):
                self._request(action.request)
            elif isinstance(action, LogEvent):
                logger.info("%s: %s", action.kind, action.detail)
                self.log.write("event", t_s=t_s, what=action.kind, detail=action.detail)

    # ------------------------------------------------------------------ vehicle requests
    def _watch_control(
        self, t_s: float, mode: FlightMode, in_air: bool, output: MissionOutput
    ) -> None:
        """Keeps the vehicle under our setpoints while the mission flies it.

        Leaving OFFBOARD / GUIDED for the autopilot's own failsafe hold (a gap in our setpoint
        stream) is taken back, at most `max_control_retakes` tries in any
        `control_retake_window_s`, a few seconds apart; any other mode (a pilot's, RTL, LAND)
        is a takeover that is never fought.
        """
        if VehicleRequest.TAKE_CONTROL in self._busy:
            return
        if self.granted and mode is not FlightMode.OFFBOARD:
            self.granted = False
            self.overridden = mode is not FlightMode.HOLD
            logger.warning(
                "vehicle left offboard control (mode %s)%s",
                mode.value,
                ": a takeover, not fought" if self.overridden else "",
            )
            self.log.write(
                "event",
                t_s=t_s,
                what="control_lost",
                detail=mode.value,
                takeover=self.overridden,
            )
        retry_takeoff = self.state.phase is Phase.TAKEOFF and self._take_control_failed
        wanted = (
            ((self.ever_granted and in_air) or retry_takeoff)
            and not self.granted
            and not self.overridden
            and output.objective is not None
            and t_s >= self._next_retake_s
        )
        if not wanted:
            return
        window_s = self.config.control_retake_window_s
        self._retakes_s = [s for s in self._retakes_s if t_s - s < window_s]
        if len(self._retakes_s) >= self.config.max_control_retakes:
            return
        self._retakes_s.append(t_s)
        self._next_retake_s = t_s + 3.0
        self.counters.control_retakes += 1
        self.log.write("event", t_s=t_s, what="control_retake", detail=mode.value)
        self._request(VehicleRequest.TAKE_CONTROL)

    def _request(self, request: VehicleRequest) -> None:
        if request in self._busy:
            return
        if request is VehicleRequest.TAKE_CONTROL and self.granted and self._in_control_mode():
            return
        self._busy.add(request)
        try:
            self._requests.put_nowait(request)
        except asyncio.QueueFull:
            self._busy.discard(request)

    def _in_control_mode(self) -> bool:
        return self.vehicle.state().mode is FlightMode.OFFBOARD

    async def _executor(self) -> None:
        """Carries out the mission's vehicle requests one at a time, off the control tick."""
        while True:
            request = await self._requests.get()
            try:
                if request is VehicleRequest.TAKE_CONTROL:
                    await self._take_control()
                elif request is VehicleRequest.LAND:
                    self.granted = False
                    await self.vehicle.land()
                self.log.write(
                    "event",
                    t_s=self.vehicle.clock.now_s(),
                    what="vehicle",
                    detail=f"{request.value}: done",
                )
            except SwarmError as exc:
                self.counters.request_failures += 1
                if request is VehicleRequest.TAKE_CONTROL:
                    self._take_control_failed = True
                logger.warning("%s failed: %s", request.value, exc)
                self.log.write(
                    "event",
                    t_s=self.vehicle.clock.now_s(),
                    what="vehicle",
                    detail=f"{request.value}: failed: {exc}",
                )
            finally:
                self._busy.discard(request)

    async def _take_control(self) -> None:
        """Arm if needed and hand the vehicle to our setpoints (OFFBOARD / GUIDED)."""
        vehicle = self.vehicle
        await vehicle.wait_ready(self.config.ready_timeout_s)
        # The setpoint stream and PX4's pre-roll run on the vehicle's clock: wait until its
        # rate is measured, or a vehicle run faster than real time gets too slow a stream.
        await vehicle.wait_for(lambda: vehicle.clock.rate_known, 10.0, "the vehicle clock")
        airborne = vehicle.state().in_air
        if vehicle.autopilot is Autopilot.ARDUPILOT and not airborne:
            # ArduCopter does not leave the ground on velocity targets: GUIDED, arm, NAV_TAKEOFF.
            await vehicle.set_mode(FlightMode.OFFBOARD)
            if not vehicle.state().armed:
                await vehicle.arm()
            altitude_m = self.config.takeoff_altitude_m or self.plan.parameters.altitude_m
            await vehicle.takeoff(altitude_m)
            await vehicle.wait_altitude(min(2.0, altitude_m * 0.5), timeout_s=60.0)
        else:
            await vehicle.start_offboard()  # neutral stream first, then OFFBOARD / GUIDED
            if not vehicle.state().armed:
                await vehicle.arm()
        self.granted = self.ever_granted = True
        self._take_control_failed = False

    async def _finish_landed(self) -> None:
        self.granted = False
        if self.vehicle.state().armed:
            with contextlib.suppress(SwarmError):
                await self.vehicle.disarm()

    # ------------------------------------------------------------------ out
    def _wire_state(self) -> DroneState | None:
        vstate = self.vehicle.state()
        if not vstate.position_valid:
            return None
        output = self.output
        battery = vstate.battery_remaining_frac
        return DroneState(
            sender=self.sysid,
            t_s=0.0,
            x_m=vstate.x_m,
            y_m=vstate.y_m,
            z_m=vstate.z_m,
            yaw_rad=vstate.yaw_rad,
            vx_m_s=vstate.vx_m_s,
            vy_m_s=vstate.vy_m_s,
            vz_m_s=vstate.vz_m_s,
            phase=self.state.phase,
            battery_frac=1.0 if battery is None else min(1.0, max(0.0, battery)),
            target_id=output.target_id if output is not None else None,
        )

    def _log_tick(
        self,
        t_s: float,
        own: OwnState | None,
        battery: float | None,
        output: MissionOutput,
        control: ControlOutput | None,
        sent: VelocityEnu | None,
        peers: dict[int, DroneState],
        pointing: CameraPointing | None,
        compute_ms: float,
    ) -> None:
        tasks = None
        comms = self.comms
        mode = output.objective.mode.name if output.objective is not None else None
        if control is not None:
            tasks = [[t.name, list(t.error)] for t in control.diagnostics.tasks]
        self.log.write(
            "tick",
            t_s=t_s,
            phase=output.phase.value,
            patrol_t_s=output.patrol_time_s,
            pose=None if own is None else [own.x_m, own.y_m, own.z_m, own.yaw_rad],
            vel=None if own is None else [own.vx_m_s, own.vy_m_s, own.vz_m_s],
            command=None
            if sent is None
            else [sent.vx_m_s, sent.vy_m_s, sent.vz_m_s, sent.omega_rad_s],
            mode=mode,
            tasks=tasks,
            target=output.target_id,
            neighbours=[
                [p.sender, p.x_m, p.y_m, p.z_m, comms.peer_age_s(p.sender) if comms else None]
                for p in peers.values()
            ],
            camera=None if pointing is None else [pointing.yaw_rad, pointing.pitch_rad],
            detections=None
            if self._pending_detections is None
            else [[d.x_m, d.y_m, d.confidence] for d in self._pending_detections],
            battery=battery,
            compute_ms=round(compute_ms, 3),
        )
