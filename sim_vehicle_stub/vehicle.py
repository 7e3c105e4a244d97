"""The stub vehicle's brain, wired: MAVLink messages and simulated time in, messages out. No I/O.

`VehicleCore` is fed decoded MAVLink messages and simulated time and answers with messages:

    core = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 950.0)), now_s=0.0)
    replies = core.handle(msg, now_s)        # COMMAND_ACK, PARAM_VALUE, MISSION_* ... to the sender
    events = core.step(now_s)                # physics, timeouts, failsafes; STATUSTEXTs to all
    stream = core.telemetry_due(now_s)       # periodic telemetry that is due now
    record = core.truth(now_s)               # the true state, for the truth log

The asyncio runner (`server.py`) owns the transport and the clock. This module only routes: the
state is `state.Vehicle`, and the rules live by concern in `modes` (modes and arming),
`setpoints` (targets and what each mode flies), `failsafes`, `telemetry` (streams and message
builders), `params` (the parameter protocol) and `missions`. Rules and their sources are listed
in docs/stub.md; the personality tables are in `personality.py`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from sim_vehicle_stub import failsafes, modes, setpoints, telemetry
from sim_vehicle_stub.params import answer_request_list, answer_request_read, apply_param_set
from sim_vehicle_stub.personality import Personality, Refusal
from sim_vehicle_stub.state import Counters, StubConfig, Vehicle
from sim_vehicle_stub.telemetry import Streams, command_ack, statustext
from swarmcore.mavlink import MAVLinkMessage, mavlink2

__all__ = ["StubConfig", "VehicleCore"]

_log = logging.getLogger(__name__)
_M = mavlink2
# ardupilotmega dialect: param1 battery mask, param2 percentage (PX4 has no such command)
MAV_CMD_BATTERY_RESET = 42651
Handler = Callable[[MAVLinkMessage, float], list[MAVLinkMessage]]


class VehicleCore:
    """One simulated vehicle. See the module docstring."""

    def __init__(self, config: StubConfig, now_s: float = 0.0) -> None:
        self.config = config
        self.vehicle = Vehicle(config, now_s)
        self.streams = Streams(self.vehicle, now_s)
        self._ready_announced = False
        self._unknown_types: set[str] = set()
        v = self.vehicle
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._ignore,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": lambda msg, now_s: modes.on_set_mode(v, msg, now_s),
            "SET_POSITION_TARGET_LOCAL_NED":
                lambda msg, now_s: setpoints.on_position_target(v, msg, now_s),
            "PARAM_REQUEST_LIST": lambda msg, now_s: answer_request_list(v.params),
            "PARAM_REQUEST_READ": lambda msg, now_s: answer_request_read(v.params, msg),
            "PARAM_SET": self._on_param_set,
            "MISSION_COUNT": self._on_mission,
            "MISSION_ITEM_INT": self._on_mission,
            "MISSION_ITEM": self._on_mission,
            "MISSION_REQUEST_LIST": self._on_mission,
            "MISSION_REQUEST_INT": self._on_mission,
            "MISSION_REQUEST": self._on_mission,
            "MISSION_CLEAR_ALL": self._on_mission,
            "MISSION_ACK": self._ignore,
            "TIMESYNC": self._on_timesync,
            "REQUEST_DATA_STREAM": self.streams.request_data_stream,
        }

    # ================================================================ the public state
    @property
    def personality(self) -> Personality:
        return self.vehicle.personality

    @property
    def counters(self) -> Counters:
        return self.vehicle.counters

    def message(self, name: str, now_s: float) -> MAVLinkMessage:
        """A telemetry message as it would be sent now, by name (e.g. "HEARTBEAT")."""
        return telemetry.build(self.vehicle, getattr(_M, f"MAVLINK_MSG_ID_{name}"), now_s)

    def stream_interval_s(self, msg_id: int) -> float | None:
        """The current interval of a stream, None when it is off."""
        return self.streams.interval_s(msg_id)

    def telemetry_due(self, now_s: float) -> list[MAVLinkMessage]:
        """Every stream message due at now_s (a few per stream at most, to catch up a stall)."""
        return self.streams.due(now_s)

    def next_due_s(self) -> float:
        """When the next stream message falls due."""
        return self.streams.next_due_s()

    # ================================================================ inbound messages
    def handle(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        """Messages answering `msg` (to be sent back to its sender). Never raises."""
        v = self.vehicle
        target_system = getattr(msg, "target_system", None)
        if target_system is not None and target_system not in (0, v.sysid):
            v.counters.wrong_target += 1
            v.badlog.warning(
                "target", time.monotonic(), "ignored %s for system %s (I am %s)", msg.get_type(),
                target_system, v.sysid,
            )
            return []
        target_component = getattr(msg, "target_component", None)
        if target_component is not None and target_component not in (0, v.compid):
            v.counters.wrong_target += 1
            return []
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            if msg.get_type() not in self._unknown_types:
                self._unknown_types.add(msg.get_type())
                _log.info("not handled (noted once): %s", msg.get_type())
            return []
        try:
            return handler(msg, now_s)
        except Exception as exc:
            v.counters.handler_errors += 1
            v.badlog.warning(
                "handler", time.monotonic(), "handler for %s raised %r", msg.get_type(), exc
            )
            _log.debug("handler raised", exc_info=True)
            return []

    def _ignore(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return []

    def _on_timesync(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        if msg.tc1 != 0:
            return []  # an answer to a request of ours; we send none
        now_ns = int((now_s - self.vehicle.boot_s) * 1e9)
        return [_M.MAVLink_timesync_message(now_ns, msg.ts1)]

    def _on_param_set(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        v = self.vehicle
        replies, changed = apply_param_set(v.params, msg, read_only=frozenset({"SYSID_THISMAV"}))
        if not replies:
            v.badlog.warning("param", time.monotonic(), "PARAM_SET of unknown %r", msg.param_id)
        name = v.params.lookup(msg.param_id, -1)
        if changed and name is not None:
            v.kin.limits = v.limits_from_params()
            v.kin.response = v.response_from_params()
            v.kin.auto_response = v.auto_response_from_params()
            _log.info("param %s = %s", name, v.params[name])
        return replies

    def _on_mission(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        """The mission protocol, for MISSION, FENCE and RALLY (`missions.MissionStore`)."""
        store, kind = self.vehicle.missions, msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_COUNT":
            return store.handle_count(msg, *src, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return store.handle_item(msg, *src, now_s, is_int=kind == "MISSION_ITEM_INT")
        if kind == "MISSION_REQUEST_LIST":
            return store.handle_request_list(msg, *src)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return store.handle_request(msg, *src)
        return store.handle_clear(msg, *src)

    # ---------------------------------------------------------------- commands
    def _on_command_long(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)
        return self._command(msg, int(msg.command), params, now_s)

    def _on_command_int(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                  msg.z)
        return self._command(msg, int(msg.command), params, now_s)

    def _command(self, msg: MAVLinkMessage, command: int, params: tuple[float, ...],
                 now_s: float) -> list[MAVLinkMessage]:
        # Every COMMAND_LONG is executed, retries (confirmation > 0) included: neither PX4
        # (Commander::handle_command) nor ArduPilot (GCS_MAVLINK::handle_command_long) looks at
        # the confirmation field or remembers earlier commands.
        v = self.vehicle
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        v.counters.commands_executed += 1
        extra: list[MAVLinkMessage] = []
        result = self._execute(command, params, now_s, extra)
        ack = command_ack(command, int(result), src_sys, src_comp)
        if (command == _M.MAV_CMD_DO_SET_MODE and v.personality.name == "px4"
                and self.config.px4_set_mode_double_ack):
            return [command_ack(command, Refusal.ACCEPTED, src_sys, src_comp), ack, *extra]
        return [ack, *extra]

    def _execute(self, command: int, p: tuple[float, ...], now_s: float,
                 extra: list[MAVLinkMessage]) -> Refusal:
        v = self.vehicle
        pers = v.personality
        if command == _M.MAV_CMD_COMPONENT_ARM_DISARM:
            return modes.cmd_arm(v, p, now_s, extra)
        if command == _M.MAV_CMD_DO_SET_MODE:
            return modes.cmd_set_mode(v, p[0], p[1], p[2], now_s, extra)
        if command == _M.MAV_CMD_NAV_TAKEOFF:
            return modes.cmd_takeoff(v, p[6], now_s, extra)
        if command == _M.MAV_CMD_NAV_LAND:
            return modes.switch_mode(v, pers.mode_by_name(pers.land_mode), now_s, extra)
        if command == _M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return modes.switch_mode(v, pers.mode_by_name(pers.rtl_mode), now_s, extra)
        if command == _M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.streams.set_interval(p[0], p[1], now_s)
        if command == _M.MAV_CMD_REQUEST_MESSAGE:
            return self.streams.request(p[0], now_s, extra)
        if command == _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self.streams.request(_M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now_s, extra)
        if command == _M.MAV_CMD_GET_HOME_POSITION:
            return self.streams.request(_M.MAVLINK_MSG_ID_HOME_POSITION, now_s, extra)
        if command == MAV_CMD_BATTERY_RESET and pers.name == "ardupilot":
            return failsafes.battery_reset(v, p[0], p[1])
        return Refusal.UNSUPPORTED

    # ================================================================ time passing
    def step(self, now_s: float) -> list[MAVLinkMessage]:
        """Advance to now_s: timeouts, failsafes, physics. Returns messages for every peer."""
        v = self.vehicle
        dt_s = now_s - v.last_step_s
        if dt_s <= 0.0:
            return []
        v.last_step_s = now_s
        out: list[MAVLinkMessage] = []
        if not self._ready_announced and v.ready(now_s):
            self._ready_announced = True
            v.home_changed = False
            out.append(statustext("EKF position estimate ready (stub)"))
            out += self.streams.announce_origin_and_home(now_s)
        if v.home_changed:  # moved at arming: ArduPilot announces it
            v.home_changed = False
            if v.personality.name == "ardupilot":
                out += self.streams.announce_origin_and_home(now_s)
        out += v.broadcasts
        v.broadcasts = []
        out += failsafes.mode_timeouts(v, now_s)
        command = setpoints.motion_command(v, now_s)
        v.kin.step(command, dt_s, motors_on=v.armed)
        out += setpoints.after_motion(v, now_s)
        v.battery.capacity_mah = v.battery_capacity_mah()
        v.battery.drain(v.battery_current_a(), dt_s)
        if v.personality.name == "px4" and not v.armed:
            # PX4 SITL's battery simulator (src/modules/simulation/battery_simulator/
            # BatterySimulator.cpp, Run): disarmed, the pack is full again
            v.battery.reset(100.0)
        out += failsafes.battery_failsafe(v, now_s)
        out += failsafes.fence_check(v, now_s)
        out += failsafes.auto_disarm(v, now_s)
        out += v.missions.tick(now_s)
        v.update_gps_noise(dt_s)
        return out

    # ================================================================ truth
    def truth(self, now_s: float) -> dict[str, object]:
        """The true state (no GPS noise) as a flat JSON-able record; see docs/stub.md."""
        v = self.vehicle
        s = v.state
        point = v.geodetic(s.north_m, s.east_m, s.down_m)
        return {
            "time_s": round(now_s - v.boot_s, 4),
            "sysid": v.sysid,
            "autopilot": v.personality.name,
            "lat_deg": point.lat_deg,
            "lon_deg": point.lon_deg,
            "alt_m": round(point.alt_m, 4),
            "north_m": round(s.north_m, 4),
            "east_m": round(s.east_m, 4),
            "down_m": round(s.down_m, 4),
            "vn_m_s": round(s.vn_m_s, 4),
            "ve_m_s": round(s.ve_m_s, 4),
            "vd_m_s": round(s.vd_m_s, 4),
            "yaw_rad": round(s.yaw_rad, 5),
            "mode": v.mode.name,
            "armed": v.armed,
            "landed": s.landed,
            "ready": v.ready(now_s),
            "battery_remaining": round(v.battery_remaining(), 5),
            "battery_v": round(v.battery_voltage_v(), 3),
            "fence_breached": v.fence_breached,
            "commands_executed": v.counters.commands_executed,
        }
