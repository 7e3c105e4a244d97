"""The MAVLink vehicle adapter: one object per drone between the agent and its autopilot.
(Over 500 lines: one link's lifecycle, handler table, waits and actions share its state; the
telemetry, commands, setpoints, link watch and autopilot strategies are apart already.)

    from companion.vehicle import VehicleAdapter, VehicleConfig, VelocityEnu
    from swarmcore.geodesy import GeoPoint

    config = VehicleConfig(link="udpin:127.0.0.1:14540", vehicle_system_id=1,
                           origin=GeoPoint(42.0, 12.0, 0.0), tlog_path=Path("logs/drone1.tlog"))
    async with VehicleAdapter(config) as vehicle, asyncio.TaskGroup() as tg:
        vehicle.start_tasks(tg)              # receive, heartbeat, link watch, rates, streamer
        await vehicle.take_control(height_m=10.0, ready_timeout_s=60)  # ready, arm, GUIDED/OFFBOARD
        for each control tick:
            state = vehicle.state()          # mission ENU frame
            vehicle.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
        await vehicle.rtl(); await vehicle.wait_landed(120); await vehicle.disarm()

`await vehicle.run()` does the same with a TaskGroup of its own (until cancelled).

Inbound messages go through an explicit table of handlers (`_handlers`); a handler that raises is
logged and the receive loop goes on; a message type that has no handler is noted once. Only
messages from the vehicle (its system id, autopilot component) are used.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from companion.motion import VelocityEnu, VelocityEnvelope
from companion.vehicle.autopilot import (
    MAV_CMD_DO_SET_MODE,
    Autopilot,
    AutopilotStrategy,
    FlightMode,
    strategy_for,
)
from companion.vehicle.commands import CommandAck, CommandClient, CommandPolicy
from companion.vehicle.linkwatch import LinkState, LinkWatch
from companion.vehicle.setpoints import SetpointStreamer
from companion.vehicle.telemetry import Readiness, TelemetryTracker, VehicleState
from companion.vehicle.tlog import TlogWriter
from companion.vehicle.vclock import VehicleClock
from swarmcore.errors import CommandError, LinkError, SwarmError
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.linkspec import LinkSpec, parse_link
from swarmcore.mavlink import (
    LinkClosed,
    LinkStats,
    MAVLinkMessage,
    MavlinkTransport,
    Received,
    SigningConfig,
    mavlink2,
)

logger = logging.getLogger(__name__)

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_COMP_ID_ONBOARD_COMPUTER = 191

# Telemetry the adapter asks for (Hz of vehicle time). ArduPilot streams little until asked.
DEFAULT_RATES_HZ: dict[str, float] = {
    "GLOBAL_POSITION_INT": 20.0,
    "ATTITUDE": 20.0,
    "SYS_STATUS": 2.0,
    "EXTENDED_SYS_STATE": 2.0,
    "GPS_RAW_INT": 2.0,
    "BATTERY_STATUS": 1.0,
    "SYSTEM_TIME": 1.0,
    "HOME_POSITION": 0.5,
}


class VehicleNotReady(SwarmError):
    """The vehicle did not become ready in time; `reasons` says what was still missing."""

    def __init__(self, readiness: Readiness, timeout_s: float) -> None:
        reasons = "; ".join(readiness.reasons)
        super().__init__(f"vehicle not ready after {timeout_s:.0f} s: {reasons}")
        self.reasons = readiness.reasons


class NotConfirmed(CommandError):
    """A command was accepted but the vehicle's heartbeat never showed its effect."""

    def __init__(self, command: int, wanted: str, seen: str) -> None:
        super().__init__(command, f"{wanted} not confirmed by the heartbeat (vehicle: {seen})")
        self.wanted = wanted
        self.seen = seen


class StateTimeout(SwarmError):
    """A wait for a vehicle state ran out of time."""


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """How to reach one vehicle and how to fly it. Times in seconds; rates in Hz."""

    link: str | LinkSpec  # pymavlink-style connection string, or one already parsed
    origin: GeoPoint
    vehicle_system_id: int = 1
    vehicle_component_id: int = 1
    own_system_id: int | None = None  # default: the vehicle's (a companion shares its sysid)
    own_component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER
    signing_key: bytes | None = None
    signing_link_id: int = 1
    tlog_path: Path | None = None
    envelope: VelocityEnvelope = field(default_factory=VelocityEnvelope)
    setpoint_rate_hz: float = 20.0
    setpoint_stale_after_s: float = 0.25
    heartbeat_period_s: float = 1.0
    link_lost_after_s: float = 4.5
    link_min_wall_gap_s: float = 1.5
    command_policy: CommandPolicy = field(default_factory=CommandPolicy)
    rates_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    px4_offboard_preroll_s: float = 1.2
    neutral_handover_s: float = 2.0
    mode_confirm_timeout_s: float = 3.0
    reconnect_delay_s: float = 1.0

    @property
    def link_spec(self) -> LinkSpec:
        return self.link if isinstance(self.link, LinkSpec) else parse_link(self.link)


Handler = Callable[[MAVLinkMessage, Received], None]


class VehicleAdapter:
    """MAVLink link to one autopilot: telemetry in, commands out, and the setpoint streamer."""

    def __init__(self, config: VehicleConfig, *, wall_s: Callable[[], float] = time.monotonic
                 ) -> None:
        self.config = config
        self._spec = config.link_spec
        self._wall_s = wall_s
        self.clock = VehicleClock(wall_s)
        self.telemetry = TelemetryTracker(LocalTangentPlane(config.origin))
        self.link = LinkWatch(config.link_lost_after_s, config.link_min_wall_gap_s)
        own_sys = config.own_system_id if config.own_system_id is not None else (
            config.vehicle_system_id)
        self.own_system_id = own_sys
        self.commands = CommandClient(self._send, config.vehicle_system_id,
                                      config.vehicle_component_id, own_system=own_sys,
                                      policy=config.command_policy)
        self.streamer = SetpointStreamer(
            self._send, self.clock, config.envelope, config.vehicle_system_id,
            config.vehicle_component_id, rate_hz=config.setpoint_rate_hz,
            stale_after_s=config.setpoint_stale_after_s, time_boot_ms=self.clock.time_boot_ms,
        )
        self.tlog: TlogWriter | None = None
        self._heartbeat_msg = mavlink2.MAVLink_heartbeat_message(
            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3
        )
        self._transport: MavlinkTransport | None = None
        self._exit = contextlib.AsyncExitStack()
        self._changed = asyncio.Event()
        self._configure = asyncio.Event()
        self._closing = False
        self._unknown_types: set[str] = set()
        self.handler_errors = 0
        self.foreign_messages = 0
        self.reopens = 0
        self.received: dict[str, int] = {}  # messages from the vehicle, by type
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat,
            "GLOBAL_POSITION_INT": self._on_global_position_int,
            "ATTITUDE": self._on_attitude,
            "SYS_STATUS": lambda m, rx: self.telemetry.on_sys_status(m, self.clock.now_s()),
            "EXTENDED_SYS_STATE":
                lambda m, rx: self.telemetry.on_extended_sys_state(m, self.clock.now_s()),
            "BATTERY_STATUS": lambda m, rx: self.telemetry.on_battery_status(m, self.clock.now_s()),
            "GPS_RAW_INT": lambda m, rx: self.telemetry.on_gps_raw_int(m, self.clock.now_s()),
            "EKF_STATUS_REPORT":
                lambda m, rx: self.telemetry.on_ekf_status_report(m, self.clock.now_s()),
            "HOME_POSITION": lambda m, rx: self.telemetry.on_home_position(m, self.clock.now_s()),
            "GPS_GLOBAL_ORIGIN":
                lambda m, rx: self.telemetry.on_gps_global_origin(m, self.clock.now_s()),
            "SYSTEM_TIME": lambda m, rx: self.clock.observe_boot_ms(int(m.time_boot_ms)),
            "COMMAND_ACK": lambda m, rx: self.commands.on_ack(m),
            "STATUSTEXT": self._on_statustext,
            # Received and deliberately unused: the vehicle's own-origin local frame must not be
            # mixed across vehicles (DESIGN.md); the rest carry nothing the adapter needs.
            "LOCAL_POSITION_NED": _ignore,
            "TIMESYNC": _ignore,
            "AUTOPILOT_VERSION": _ignore,
            "PARAM_VALUE": _ignore,
        }

    # ------------------------------------------------------------------ lifecycle
    async def __aenter__(self) -> VehicleAdapter:
        await self.open()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.close()

    async def open(self) -> None:
        """Open the tlog and the link (LinkError if the link cannot be opened)."""
        if self.config.tlog_path is not None:
            self.tlog = TlogWriter(self.config.tlog_path,
                                   stream=self._spec.kind in ("tcp", "tcpin", "serial"))
            self._exit.callback(self.tlog.close)
        self._transport = await self._open_transport()

    async def close(self) -> None:
        self._closing = True
        if self._transport is not None:
            await self._transport.close()
        await self._exit.aclose()

    async def _open_transport(self) -> MavlinkTransport:
        signing = None
        if self.config.signing_key is not None:
            signing = SigningConfig(
                key=self.config.signing_key, link_id=self.config.signing_link_id,
                require_signed=True,
                allow_unsigned=frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS}),
            )
        transport = MavlinkTransport(
            self._spec, system_id=self.own_system_id, component_id=self.config.own_component_id,
            signing=signing, tap=self.tlog.tap if self.tlog is not None else None,
        )
        await transport.open()
        return transport

    def start_tasks(self, tg: asyncio.TaskGroup) -> None:
        """Start the adapter's tasks in the caller's TaskGroup (after `open`)."""
        if self._transport is None:
            raise LinkError("VehicleAdapter.start_tasks before open()")
        tg.create_task(self._receive_loop(), name="vehicle-receive")
        tg.create_task(self._heartbeat_loop(), name="vehicle-heartbeat")
        tg.create_task(self._watch_loop(), name="vehicle-linkwatch")
        tg.create_task(self._configure_loop(), name="vehicle-configure")
        tg.create_task(self.streamer.run(), name="vehicle-setpoints")

    async def run(self) -> None:
        """Open, run every task in an own TaskGroup until cancelled, close."""
        async with self, asyncio.TaskGroup() as tg:
            self.start_tasks(tg)

    # ------------------------------------------------------------------ sending
    def _send(self, msg: MAVLinkMessage) -> None:
        transport = self._transport
        if transport is not None:
            transport.send(msg)

    # ------------------------------------------------------------------ tasks
    async def _receive_loop(self) -> None:
        while True:
            transport = self._transport
            assert transport is not None
            try:
                rx = await transport.recv()
            except LinkClosed:
                if self._closing:
                    return
                await self._reopen()
                continue
            self.dispatch(rx)

    async def _reopen(self) -> None:
        """A stream link (tcp, serial) closed under us: open it again, patiently."""
        attempt = 0
        while not self._closing:
            attempt += 1
            try:
                transport = await self._open_transport()
                if self._closing:  # closed while we were reconnecting
                    await transport.close()
                    return
                self._transport = transport
                self.reopens += 1
                logger.info("link %s reopened (attempt %d)", self._spec, attempt)
                return
            except LinkError as exc:
                if attempt == 1 or attempt % 10 == 0:
                    logger.warning("cannot reopen %s (attempt %d): %s", self._spec, attempt, exc)
                await asyncio.sleep(min(5.0, self.config.reconnect_delay_s * attempt))

    async def _heartbeat_loop(self) -> None:
        while True:
            self._send(self._heartbeat_msg)
            await self.clock.sleep(self.config.heartbeat_period_s)

    async def _watch_loop(self) -> None:
        previous = self.link.state
        while True:
            state = self.link.update(self.clock.now_s(), self._wall_s())
            if state is not previous:
                if state is LinkState.LOST and self._spec.kind in ("tcp", "serial"):
                    # A dead stream will not come back by itself: close it, the receive loop
                    # opens it again.
                    transport = self._transport
                    if transport is not None:
                        await transport.close()
                self._notify()
                previous = state
            await asyncio.sleep(0.2)

    async def _configure_loop(self) -> None:
        """After the first heartbeat and after every reconnection: ask for telemetry rates."""
        while True:
            await self._configure.wait()
            self._configure.clear()
            await self.request_rates()

    async def request_rates(self) -> None:
        """SET_MESSAGE_INTERVAL for each wanted message; a refused one is logged, not fatal."""
        rates = dict(self.config.rates_hz)
        strategy = self.strategy
        if strategy is not None:
            rates.update({k: v for k, v in strategy.extra_rates_hz.items() if k not in rates})
        for name, rate_hz in rates.items():
            msg_id = getattr(mavlink2, f"MAVLINK_MSG_ID_{name}", None)
            if msg_id is None or not (math.isfinite(rate_hz) and rate_hz > 0.0):
                logger.warning("cannot request %s at %s Hz", name, rate_hz)
                continue
            try:
                await self.commands.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id),
                                                 1e6 / rate_hz)
            except CommandError as exc:
                logger.warning("rate request for %s refused: %s", name, exc)

    # ------------------------------------------------------------------ inbound
    def dispatch(self, rx: Received) -> None:
        """Hand one inbound message to its handler; never raises."""
        msg = rx.msg
        if (msg.get_srcSystem() != self.config.vehicle_system_id
                or msg.get_srcComponent() != self.config.vehicle_component_id):
            self.foreign_messages += 1
            return
        kind = msg.get_type()
        self.received[kind] = self.received.get(kind, 0) + 1
        handler = self._handlers.get(kind)
        if handler is None:
            if kind not in self._unknown_types:
                self._unknown_types.add(kind)
                logger.info("no handler for %s from the vehicle (noted once)", kind)
            return
        try:
            handler(msg, rx)
        except Exception:
            self.handler_errors += 1
            logger.exception("handler for %s raised; the link goes on", kind)
        self._notify()

    def _notify(self) -> None:
        """Wake every `wait_for`: the current event fires, later waiters get a fresh one."""
        self._changed.set()
        self._changed = asyncio.Event()

    def _on_heartbeat(self, msg: MAVLinkMessage, rx: Received) -> None:
        self.telemetry.on_heartbeat(msg, self.clock.now_s())
        if self.telemetry.autopilot is None:
            return
        before = self.link.state
        self.link.heartbeat(self.clock.now_s(), self._wall_s())
        if before is not LinkState.CONNECTED:
            logger.info("vehicle %d is %s, mode %s, %s", self.config.vehicle_system_id,
                        self.telemetry.autopilot.value,
                        strategy_for(self.telemetry.autopilot).mode_name(
                            self.telemetry.custom_mode),
                        "armed" if self.telemetry.armed else "disarmed")
            self._send(self._heartbeat_msg)  # answer at once: udpin links learn their peer now
            self._configure.set()

    def _on_global_position_int(self, msg: MAVLinkMessage, rx: Received) -> None:
        self.clock.observe_boot_ms(int(msg.time_boot_ms))
        self.telemetry.on_global_position_int(msg, self.clock.now_s(), self._wall_s())

    def _on_attitude(self, msg: MAVLinkMessage, rx: Received) -> None:
        self.clock.observe_boot_ms(int(msg.time_boot_ms))
        self.telemetry.on_attitude(msg, self.clock.now_s())

    def _on_statustext(self, msg: MAVLinkMessage, rx: Received) -> None:
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
        logger.info("vehicle says: %s", text.rstrip("\x00"))

    # ------------------------------------------------------------------ state
    def state(self) -> VehicleState:
        """The drone's state now, in the mission ENU frame."""
        return self.telemetry.state(self.clock.now_s())

    @property
    def autopilot(self) -> Autopilot | None:
        return self.telemetry.autopilot

    @property
    def strategy(self) -> AutopilotStrategy | None:
        """How to treat the autopilot on the link (None before its first heartbeat)."""
        autopilot = self.telemetry.autopilot
        return None if autopilot is None else strategy_for(autopilot)

    @property
    def armed(self) -> bool:
        return self.telemetry.armed

    @property
    def in_air(self) -> bool:
        return self.state().in_air

    @property
    def link_stats(self) -> LinkStats | None:
        """The current transport's counters (frames, bytes, bad frames by kind)."""
        return self._transport.stats if self._transport is not None else None

    @property
    def link_state(self) -> LinkState:
        return self.link.state

    def readiness(self) -> Readiness:
        return self.telemetry.readiness(self._wall_s())

    async def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Wait (wall time) until `predicate()` holds, re-checked on every inbound message and
        link-state change; StateTimeout names `what` when time runs out."""
        try:
            async with asyncio.timeout(timeout_s):
                while not predicate():
                    await self._changed.wait()
        except TimeoutError:
            raise StateTimeout(f"timed out after {timeout_s:.1f} s waiting for {what}") from None

    async def wait_connected(self, timeout_s: float = 10.0) -> None:
        await self.wait_for(lambda: self.link.connected, timeout_s, "the vehicle's heartbeat")

    async def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Wait until the vehicle can fly; VehicleNotReady lists what is still missing."""
        deadline = self._wall_s() + timeout_s
        next_home_request = 0.0
        while True:
            readiness = self.readiness()
            if readiness.ready:
                logger.info("vehicle ready")
                return
            now = self._wall_s()
            if now >= deadline:
                raise VehicleNotReady(readiness, timeout_s)
            if (self.link.connected and self.telemetry.home is None
                    and now >= next_home_request):
                next_home_request = now + 2.0
                await self._request_message_quietly(mavlink2.MAVLINK_MSG_ID_HOME_POSITION)
            with contextlib.suppress(StateTimeout):
                await self.wait_for(lambda: self.readiness().ready, min(1.0, deadline - now),
                                    "readiness")

    async def _request_message_quietly(self, msg_id: int) -> None:
        try:
            await self.commands.command_long(MAV_CMD_REQUEST_MESSAGE, float(msg_id),
                                             policy=CommandPolicy(try_timeout_s=0.5, tries=1,
                                                                 temporarily_rejected_tries=1))
        except CommandError as exc:
            logger.debug("REQUEST_MESSAGE %d: %s", msg_id, exc)

    # ------------------------------------------------------------------ actions
    async def command_long(self, command: int, *params: float) -> CommandAck:
        """Any COMMAND_LONG to the autopilot (raises CommandRejected / Unsupported / Timeout)."""
        return await self.commands.command_long(command, *params)

    async def arm(self, *, force: bool = False, confirm: bool = True) -> CommandAck:
        """Arm; `force` skips the pre-arm checks (the strategy's magic: PX4 21196, ArduPilot 2989),
        for tests only.
        Waits for the heartbeat to show the vehicle armed (NotConfirmed otherwise)."""
        return await self._arm_disarm(True, force=force, confirm=confirm)

    async def disarm(self, *, force: bool = False, confirm: bool = True) -> CommandAck:
        """Disarm (stops the setpoint stream first); `force` disarms even in the air."""
        self.streamer.stop()
        return await self._arm_disarm(False, force=force, confirm=confirm)

    async def _arm_disarm(self, arm: bool, *, force: bool, confirm: bool) -> CommandAck:
        strategy = self._require_strategy()
        magic = strategy.force_arm_magic if arm else strategy.force_disarm_magic
        ack = await self.commands.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                                               magic if force else 0.0)
        if confirm:
            what = "armed" if arm else "disarmed"
            try:
                await self.wait_for(lambda: self.telemetry.armed is arm,
                                    self.config.mode_confirm_timeout_s, what)
            except StateTimeout:
                seen = "armed" if self.telemetry.armed else "disarmed"
                raise NotConfirmed(MAV_CMD_COMPONENT_ARM_DISARM, what, seen) from None
        return ack

    def _require_strategy(self) -> AutopilotStrategy:
        strategy = self.strategy
        if strategy is None:
            raise LinkError("no heartbeat from the autopilot yet")
        return strategy

    async def set_mode(self, mode: FlightMode, *, confirm: bool = True) -> CommandAck:
        """DO_SET_MODE as this autopilot encodes `mode`; waits for the heartbeat to show it."""
        strategy = self._require_strategy()
        request = strategy.mode_request(mode, armed=self.telemetry.armed)
        ack = await self.commands.command_long(
            MAV_CMD_DO_SET_MODE, request.param1_base_mode, request.param2_custom_mode,
            request.param3_custom_submode,
        )
        if confirm:
            try:
                await self.wait_for(lambda: self.telemetry.mode is mode,
                                    self.config.mode_confirm_timeout_s, f"mode {mode.name}")
            except StateTimeout:
                raise NotConfirmed(MAV_CMD_DO_SET_MODE, f"mode {mode.name}",
                                   strategy.mode_name(self.telemetry.custom_mode)) from None
        return ack

    async def takeoff(self, height_m: float) -> CommandAck:
        """NAV_TAKEOFF to `height_m` above home, as this autopilot encodes it (arm first; on
        ArduCopter the vehicle must be in GUIDED)."""
        if not (math.isfinite(height_m) and 0.5 <= height_m <= 500.0):
            raise ValueError(f"takeoff height {height_m} m is outside 0.5..500")
        params = self._require_strategy().takeoff_params(height_m, self.telemetry.home_alt_m)
        return await self.commands.command_long(MAV_CMD_NAV_TAKEOFF, *params)

    async def start_offboard(self) -> CommandAck:
        """Neutral setpoints first, then OFFBOARD (PX4) / GUIDED (ArduPilot); the neutral stream
        goes on until the controller's first `submit` (or `neutral_handover_s` later)."""
        strategy = self._require_strategy()
        cfg = self.config
        if strategy.setpoint_before_offboard:
            self.streamer.neutral_for(cfg.px4_offboard_preroll_s + cfg.neutral_handover_s)
            await self.clock.sleep(cfg.px4_offboard_preroll_s)
        else:
            self.streamer.neutral_for(cfg.neutral_handover_s)
        try:
            ack = await self.set_mode(FlightMode.OFFBOARD)
        except BaseException:
            self.streamer.stop()
            raise
        self.streamer.neutral_for(cfg.neutral_handover_s)
        return ack

    async def take_control(self, height_m: float, ready_timeout_s: float) -> None:
        """Wait until the vehicle can fly, then arm if needed and put it under our setpoints
        (from the ground: the take-off to `height_m` above home, as the autopilot wants it)."""
        await self.wait_ready(ready_timeout_s)
        # The setpoint stream and PX4's pre-roll run on the vehicle's clock: wait until its
        # rate is measured, or a vehicle run faster than real time gets too slow a stream.
        await self.wait_for(lambda: self.clock.rate_known, 10.0, "the vehicle clock")
        await self._require_strategy().take_control(self, height_m)

    def submit(self, command: VelocityEnu) -> VelocityEnu:
        """The control tick's command (mission ENU); returns what will be sent (clamped)."""
        return self.streamer.submit(command)

    async def hold(self) -> CommandAck:
        self.streamer.stop()
        return await self.set_mode(FlightMode.HOLD)

    async def rtl(self) -> CommandAck:
        self.streamer.stop()
        return await self.set_mode(FlightMode.RTL)

    async def land(self) -> CommandAck:
        self.streamer.stop()
        return await self.set_mode(FlightMode.LAND)

    async def wait_altitude(self, height_m: float, timeout_s: float,
                            tolerance_m: float = 0.5) -> None:
        """Wait until the height above home is within `tolerance_m` below `height_m` or above."""
        await self.wait_for(lambda: self.telemetry.relative_alt_m >= height_m - tolerance_m,
                            timeout_s, f"height {height_m:.1f} m above home")

    async def wait_landed(self, timeout_s: float) -> None:
        """Wait until the vehicle is on the ground (landed state, or disarmed)."""
        await self.wait_for(lambda: not self.state().in_air or not self.telemetry.armed,
                            timeout_s, "landing")


def _ignore(msg: MAVLinkMessage, rx: Received) -> None:
    del msg, rx
