"""One drone's agent: the wiring of the vehicle adapter, the swarm comms and the tick.

    async with asyncio.TaskGroup():
        vehicle    receive / heartbeat / link watch / setpoint streamer  (companion.vehicle)
        comms      teammates' states, alerts, commands; own state out   (companion.comms);
                   commands obeyed only when signed by the plan's ground station key
        requests   take control, land, disarm: one at a time, off the tick  (here)
        progress   the patrol's progress to disk (companion.progress), off the loop (here)
        control    the tick (companion.tick): vehicle state and drained comms in, one command
                   out, typed flight-log records (companion.flightlog)

The logic lives in `companion.tick` (mission machine, ownership policy, controller, camera) and
the modules it calls; this one only moves data between them and the outside. Time is the
vehicle's (`VehicleClock`, from its time_boot_ms), so the agent follows a simulated vehicle run
faster than real time without being told. The tick is the only source of setpoints: if it stalls,
the streamer stops and the autopilot's own failsafe acts.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from dataclasses import dataclass, field

from companion.comms.drone_comms import DroneComms, PeerEventKind
from companion.config import AgentConfig
from companion.flightlog import EndRecord, FlightLog, StartRecord
from companion.perception.detector import DetectionScenario, SimulatedDetector
from companion.progress import Progress, progress_path, read_progress, write_progress
from companion.tick import Ticker, TickInputs, TickOutput
from companion.vehicle import LinkState, VehicleAdapter, VehicleConfig
from swarmcore.auth import Verifier
from swarmcore.bus import Bus
from swarmcore.errors import PlanError, SwarmError
from swarmcore.logsetup import RateLimitedLog
from swarmcore.nodeauth import NodeAuth
from swarmcore.plan import Plan, drone_digest
from swarmcore.wire import ControlHolder, DroneState, DroneStatus, Keys, Phase

logger = logging.getLogger(__name__)

LOST_KINDS = (PeerEventKind.VANISHED, PeerEventKind.STALE, PeerEventKind.NO_POSE)


class _Finished(Exception):
    """Raised inside the agent's TaskGroup when the mission is over, to stop its tasks."""


class HomeNotFlyable(SwarmError):
    """The vehicle's home does not fit the plan (one line: why); nothing was armed."""


@dataclass
class AgentCounters:
    late_ticks: int = 0
    request_failures: int = 0
    phases: list[str] = field(default_factory=list)


class Agent:
    """One drone's agent, built from its configuration and its plan."""

    def __init__(self, config: AgentConfig, plan: Plan) -> None:
        self.config = config
        self.plan = plan
        self.sysid = config.sysid
        detector = None
        if config.scenario is not None:
            seed = config.detector_seed if config.detector_seed is not None else self.sysid
            detector = SimulatedDetector(DetectionScenario.from_file(config.scenario), seed=seed)
        self.ticker = Ticker(plan, config, detector)
        self.counters = AgentCounters()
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
        self._requests: asyncio.Queue[str] = asyncio.Queue(maxsize=4)
        self._waiting_log = RateLimitedLog(logger, period_s=10.0)
        self.progress_path = progress_path(config.progress_dir, self.sysid)
        self._progress_queued: Progress | None = None
        self._progress_written: Progress | None = None
        self._progress_due = asyncio.Event()
        self._disarm_asked = False
        self._restore_progress()

    def _restore_progress(self) -> None:
        """A progress file of this flight, not finished: start waiting for the swap's RESUME."""
        progress = read_progress(self.progress_path)  # ConfigError: unreadable (exit 2)
        if progress is None:
            return
        if self.ticker.restore(progress):
            logger.warning("patrol progress found in %s: tau = %.1f s (%s); waiting on the "
                           "ground for a fresh battery and the operator's resume",
                           self.progress_path, progress.tau_s, progress.status.value)
            self._progress_queued = self._progress_written = progress
        else:
            logger.info("progress file %s is not this flight's (or finished): starting afresh",
                        self.progress_path)

    def node_auth(self) -> NodeAuth:
        """This drone's tags and checks for the plan's nodes (swarmcore.nodeauth); PlanError
        when the plan lists no node keys, ConfigError when this drone's key is missing or is
        not the one the plan lists."""
        if not self.plan.node_keys:
            raise PlanError("the plan lists no node keys, so teammates could not check what "
                            "this drone publishes nor it theirs: offer it with `groundstation "
                            "distribute`, which adds them")
        return NodeAuth(self.config.node_key(), self.sysid, self.plan.mission_id,
                        self.plan.node_keys)

    async def run(self) -> str:
        """Fly the mission; returns why it ended ("landed", or a failure's text). Raises
        HomeNotFlyable when the vehicle's home does not fit the plan."""
        node_auth = self.node_auth()
        self.log.append(StartRecord(
            sysid=self.sysid, mission_id=self.plan.mission_id,
            origin=self.plan.origin.model_dump(), digest=drone_digest(self.plan, self.sysid),
            config=self.config.model_dump(mode="json"),
        ))
        reason = "stopped"
        try:
            async with contextlib.AsyncExitStack() as stack:
                await stack.enter_async_context(self.vehicle)
                bus = await stack.enter_async_context(Bus.open(self.config.bus))
                if self.plan.ground_station_key is None:
                    logger.warning("no ground station key (the plan names none, no --gs-key): "
                                   "every command and plan offer will be refused")
                self.comms = DroneComms(
                    bus, Keys(self.plan.mission_id), self.sysid, self.vehicle.clock,
                    stale_after_s=self.config.peer_stale_after_s,
                    state_rate_hz=self.config.state_rate_hz,
                    verifier=Verifier(self.plan.ground_station_key), auth=node_auth,
                )
                reason = await self._run_tasks(self.comms)
        finally:
            self._flush_progress()
            counters = {**self.ticker.counters, **self.counters.__dict__,
                        "log_dropped": self.log.dropped}
            self.log.append(EndRecord(
                t_s=self.vehicle.clock.now_s(), reason=reason, counters=counters,
                comms_drops=dict(self.comms.drops) if self.comms is not None else {},
            ))
            self.log.close()
        if reason.startswith("refused: "):
            raise HomeNotFlyable(reason.removeprefix("refused: "))
        return reason

    async def _run_tasks(self, comms: DroneComms) -> str:
        reason = "stopped"
        try:
            async with asyncio.TaskGroup() as tg:
                self.vehicle.start_tasks(tg)
                tg.create_task(comms.run(), name="comms")
                tg.create_task(comms.run_state_publisher(self._wire_state), name="state-out")
                tg.create_task(self._carry_out_requests(), name="vehicle-requests")
                tg.create_task(self._write_progress(), name="progress")
                reason = await self._control_loop(comms)
                raise _Finished  # cancels every task of the group
        except* _Finished:
            pass
        return reason

    async def _control_loop(self, comms: DroneComms) -> str:
        clock = self.vehicle.clock
        period_s = 1.0 / self.config.control_rate_hz
        next_s = clock.now_s()
        while True:
            now_s = clock.now_s()
            ended = self.tick(now_s, comms)
            if ended is not None:
                if ended.startswith("landed") and self.vehicle.state().armed:
                    with contextlib.suppress(SwarmError):
                        await self.vehicle.disarm()
                return ended
            next_s += period_s
            now_s = clock.now_s()
            if next_s < now_s:
                self.counters.late_ticks += 1
                next_s = now_s  # late: no burst to catch up
            await clock.sleep(next_s - now_s)

    def tick(self, t_s: float, comms: DroneComms) -> str | None:
        """Gather, step the ticker, carry out its output; the end reason when the flight is over."""
        vstate = self.vehicle.state()
        readiness = self.vehicle.readiness()
        link_ok = self.vehicle.link_state is LinkState.CONNECTED
        peers = comms.peers()
        out = self.ticker.step(TickInputs(
            t_s=t_s,
            vehicle=vstate,
            link_ok=link_ok,
            ready=readiness.ready,
            stream_gap_s=self.vehicle.streamer.longest_gap_s(t_s),
            peers=peers,
            peer_ages_s={i: comms.peer_age_s(i) or 0.0 for i in peers},
            lost=tuple(e.drone_id for e in comms.drain_peer_events() if e.kind in LOST_KINDS),
            alerts=tuple(comms.drain_alerts()),
            commands=tuple(comms.drain_commands()),
            wall_unix_s=time.time(),
        ))
        self._carry_out(out, comms)
        self._note_progress()
        if out.phase is Phase.AWAIT_SWAP:
            if vstate.armed and not vstate.in_air and not self._disarm_asked:
                self._disarm_asked = True  # before a person comes near the propellers
                self._request("disarm")
        else:
            self._disarm_asked = False
        if out.refused is not None:
            logger.error("refusing to fly: %s", out.refused)
            return f"refused: {out.refused}"
        if out.phase is Phase.WAIT and not readiness.ready:
            self._waiting_log.warning("not-ready", time.monotonic(),
                                      "waiting for the vehicle: %s", readiness)
        if out.phase is Phase.LANDED and self.config.exit_when_landed:
            by_pilot = out.holder is ControlHolder.PILOT
            return "landed (pilot had control)" if by_pilot else "landed"
        lost_s = t_s - self.ticker.mission.since_s
        if out.phase is Phase.LINK_LOST and lost_s > self.config.link_lost_exit_s:
            logger.error("no vehicle link for %.0f s: giving up (the autopilot's failsafe has it)",
                         lost_s)
            return "vehicle link lost"
        return None

    def _carry_out(self, out: TickOutput, comms: DroneComms) -> None:
        if out.command is not None:
            self.vehicle.submit(out.command)
        for alert in out.alerts:
            try:
                comms.publish_alert(alert)
            except SwarmError as exc:
                logger.warning("alert not published: %s", exc)
        if out.land:
            self._request("land")
        if out.take_control:
            self._request("take_control")
        for event in out.events:
            if event.what == "phase_change":
                self.counters.phases.append(str(event.detail))
            self.log.append(event)
        if out.record is not None:
            self.log.append(out.record)

    def _request(self, request: str) -> None:
        try:
            self._requests.put_nowait(request)
        except asyncio.QueueFull:
            logger.warning("vehicle request %s dropped: too many pending", request)
            if request == "take_control":
                self.ticker.took_control(False)

    async def _carry_out_requests(self) -> None:
        """The tick's vehicle requests, one at a time, off the tick."""
        while True:
            request = await self._requests.get()
            ok = False
            try:
                if request == "take_control":
                    height_m = self.config.takeoff_altitude_m or self.plan.parameters.altitude_m
                    await self.vehicle.take_control(height_m, self.config.ready_timeout_s)
                elif request == "disarm":
                    await self.vehicle.disarm()
                else:
                    await self.vehicle.land()
                ok = True
            except SwarmError as exc:
                self.counters.request_failures += 1
                logger.warning("%s failed: %s", request, exc)
            finally:
                if request == "take_control":
                    self.ticker.took_control(ok)
            self.log.write("event", t_s=self.vehicle.clock.now_s(), what="vehicle",
                           detail=f"{request}: {'done' if ok else 'failed'}")

    # -- the patrol's progress on disk --------------------------------------------------------
    def _note_progress(self) -> None:
        progress = self.ticker.progress(time.time())
        if progress is not None and progress.worth_writing(self._progress_queued):
            self._progress_queued = progress
            self._progress_due.set()

    async def _write_progress(self) -> None:
        """Writes the latest progress noted by the tick, in a thread (it syncs the file)."""
        while True:
            await self._progress_due.wait()
            self._progress_due.clear()
            progress = self._progress_queued
            if progress is None or progress == self._progress_written:
                continue
            try:
                await asyncio.to_thread(write_progress, self.progress_path, progress)
                self._progress_written = progress
            except OSError as exc:
                logger.error("patrol progress not saved to %s: %s", self.progress_path, exc)

    def _flush_progress(self) -> None:
        """At the end: the last progress (the patrol finished, the wait) must be on disk."""
        progress = self.ticker.progress(time.time())
        if progress is None:
            return
        try:
            write_progress(self.progress_path, progress)
        except OSError as exc:
            logger.error("patrol progress not saved to %s: %s", self.progress_path, exc)

    def _wire_state(self) -> DroneState | DroneStatus | None:
        vstate = self.vehicle.state()
        link_ok = self.vehicle.link_state is LinkState.CONNECTED
        return self.ticker.wire_state(vstate, link_ok, self.vehicle.clock.now_s())
