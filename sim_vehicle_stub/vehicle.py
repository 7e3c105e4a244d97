"""The stub vehicle's brain: modes, arming, commands, setpoints, failsafes, telemetry. No I/O.

`VehicleCore` is fed decoded MAVLink messages and simulated time and answers with messages:

    core = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0)), now_s=0.0)
    replies = core.handle(msg, now_s)        # COMMAND_ACK, PARAM_VALUE, MISSION_* ... to the sender
    events = core.step(now_s)                # physics, timeouts, failsafes; STATUSTEXTs to all
    stream = core.telemetry_due(now_s)       # periodic telemetry that is due now
    record = core.truth(now_s)               # the true state, for the truth log

The asyncio runner (`server.py`) owns the transport and the clock; this module only decides.
Rules modelled are listed in docs/stub.md; the personality tables are in `personality.py`.
"""

from __future__ import annotations

import logging
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from sim_vehicle_stub.kinematics import (
    HOVER,
    KinematicLimits,
    Kinematics,
    MotionCommand,
    Vec3,
    VehicleState,
    WindModel,
)
from sim_vehicle_stub.missions import MissionStore
from sim_vehicle_stub.params import ParamStore
from sim_vehicle_stub.personality import (
    PERSONALITIES,
    AutopilotName,
    Behaviour,
    FlightMode,
    Personality,
    Refusal,
)
from swarmcore.frames import ned_to_enu, wrap_pi
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.logsetup import RateLimitedLog
from swarmcore.mavlink import MAVLinkMessage, mavlink2

_log = logging.getLogger(__name__)
_M = mavlink2

FORCE_DISARM_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that disarms in the air (both)
# PX4 acts on a lost offboard signal this long after COM_OF_LOSS_T has run out (measured on PX4
# SITL with the default parameters: AUTO.RTL 1.1-1.5 s after the last setpoint, COM_OF_LOSS_T 1 s).
PX4_FAILSAFE_REACTION_S = 0.3
# COM_OBL_RC_ACT -> the mode PX4 ends in without RC (0-2 ask for POSCTL/ALTCTL/STABILIZED, which
# cannot run without RC: PX4 falls back to its RC-loss action, NAV_RCL_ACT = Return; measured).
PX4_OFFBOARD_LOSS_MODES: dict[int, str | None] = {
    0: "AUTO.RTL", 1: "AUTO.RTL", 2: "AUTO.RTL", 3: "AUTO.RTL", 4: "AUTO.LAND", 5: "AUTO.LOITER",
    6: None, 7: None,  # 6 terminate, 7 disarm: motors off
}
MAX_SETPOINT_SPEED_M_S = 50.0
MAX_SETPOINT_DISTANCE_M = 100_000.0
MAX_SETPOINT_YAW_RATE_RAD_S = 20.0
MAX_SETPOINT_YAW_RAD = 4.0 * math.pi
TARGET_REACHED_M = 0.3
LAND_DISARM_DELAY_ARDUPILOT_S = 1.0
MAX_CATCH_UP = 10  # stream messages sent at once for one stream after the loop fell behind

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
_POS_BITS = 0b111
_VEL_BITS = 0b111000
_ACC_BITS = 0b111000000
_FORCE_BIT = 512
_YAW_BIT = 1024
_YAW_RATE_BIT = 2048

STREAMABLE: frozenset[int] = frozenset({
    _M.MAVLINK_MSG_ID_HEARTBEAT,
    _M.MAVLINK_MSG_ID_SYS_STATUS,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    _M.MAVLINK_MSG_ID_ATTITUDE,
    _M.MAVLINK_MSG_ID_HOME_POSITION,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS,
    _M.MAVLINK_MSG_ID_SYSTEM_TIME,
    _M.MAVLINK_MSG_ID_GPS_RAW_INT,
    _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
})
REQUESTABLE: frozenset[int] = STREAMABLE | {_M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
# Messages that exist only once the position estimate does
_NEEDS_ESTIMATE = frozenset({
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    _M.MAVLINK_MSG_ID_HOME_POSITION,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
})


@dataclass(frozen=True, slots=True)
class StubConfig:
    """Everything a stub vehicle is started with (the CLI builds it)."""

    home: GeoPoint
    system_id: int = 1
    component_id: int = 1
    autopilot: AutopilotName = "px4"
    ready_after_s: float | None = None  # EKF absolute position; None: the personality's
    prearm_after_s: float | None = None  # pre-arm health bit; None: the personality's lead
    wind_speed_m_s: float = 0.0
    wind_seed: int = 0
    gps_noise_m: float = 0.0
    gps_seed: int = 0
    params: dict[str, float] = field(default_factory=dict)
    limits: KinematicLimits = field(default_factory=KinematicLimits)
    # PX4 main between PR #24704 and its fix #27343 (2026-05) acked DO_SET_MODE twice: ACCEPTED
    # from mavlink_receiver at once, then Commander's verdict (as measured on 2026-03 SITL).
    px4_set_mode_double_ack: bool = False


@dataclass(slots=True)
class Counters:
    """What the vehicle dropped or refused, by reason (bad frames are counted by the transport)."""

    wrong_target: int = 0
    setpoints_accepted: int = 0
    setpoints_refused: int = 0
    setpoints_ignored: int = 0  # valid, but not in OFFBOARD/GUIDED
    commands_executed: int = 0
    handler_errors: int = 0
    telemetry_sent: int = 0
    telemetry_skipped: int = 0  # stream messages dropped because the loop fell behind


@dataclass(frozen=True, slots=True)
class _Setpoint:
    command: MotionCommand
    is_velocity: bool
    time_s: float


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class VehicleCore:
    """One simulated vehicle. See the module docstring."""

    def __init__(self, config: StubConfig, now_s: float = 0.0) -> None:
        self.config = config
        self.personality: Personality = PERSONALITIES[config.autopilot]
        self.ready_after_s = (config.ready_after_s if config.ready_after_s is not None
                              else self.personality.ready_after_s)
        self.prearm_after_s = (
            config.prearm_after_s if config.prearm_after_s is not None
            else max(0.0, self.ready_after_s - self.personality.prearm_lead_s))
        self.sysid = config.system_id
        self.compid = config.component_id
        self.params = ParamStore(self.personality.params, bytewise=self.personality.param_bytewise)
        for name, value in config.params.items():
            self.params.set_initial(name, value)
        if "SYSID_THISMAV" in self.params.names():
            self.params.set_initial("SYSID_THISMAV", config.system_id)
        # The EKF origin: both autopilots set it where their EKF first has an absolute position,
        # which is the boot point (--home): the vehicle does not move before. LOCAL_POSITION_NED
        # and the kinematics' NED frame are about it; the ground is down = 0.
        self.origin: GeoPoint = config.home
        self.plane = LocalTangentPlane(config.home)
        # Home, in that frame: the boot point, then wherever the vehicle is when it arms.
        self.home_ned: Vec3 = (0.0, 0.0, 0.0)
        wind = (
            WindModel(config.wind_speed_m_s, config.wind_seed)
            if config.wind_speed_m_s > 0.0 else None
        )
        self.kin = Kinematics(self._limits_from_params(), wind)
        self.missions = MissionStore(self.sysid, self.compid, self.plane)
        self.counters = Counters()
        self.boot_s = now_s
        self.last_step_s = now_s
        self.armed = False
        self.mode: FlightMode = self.personality.mode_by_name(self.personality.boot_mode)
        self.hold_target: Vec3 = (0.0, 0.0, 0.0)
        self.hold_yaw_rad = 0.0
        self.setpoint: _Setpoint | None = None
        self.last_setpoint_s: float | None = None  # the newest valid setpoint, in any mode
        self.guided_stopped = False
        self.guided_takeoff_down_m: float | None = None
        self.takeoff_down_m: float | None = None
        self.rtl_phase = "climb"
        self.rtl_height_m = 0.0
        self.land_point: tuple[float, float] = (0.0, 0.0)
        self.armed_s = 0.0
        self.flown_since_arm = False
        self.landed_since_s: float | None = None
        self.consumed_mah = 0.0
        self.low_battery_latched = False
        self.fence_breached = False
        self._ready_announced = False
        self._broadcasts: list[MAVLinkMessage] = []  # for every peer, sent at the next step
        self._gps_rng = random.Random(config.gps_seed)
        self._gps_offset: Vec3 = (0.0, 0.0, 0.0)
        self._intervals_s: dict[int, float] = {
            msg_id: 1.0 / hz for msg_id, hz in self.personality.default_rates_hz.items()
        }
        self._next_due_s: dict[int, float] = dict.fromkeys(self._intervals_s, now_s)
        # keyed on wall time, so the logs stay sparse at any speed-up
        self._badlog = RateLimitedLog(_log, period_s=5.0)
        self._handlers: dict[str, Callable[[MAVLinkMessage, float], list[MAVLinkMessage]]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_position_target,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_COUNT": self._on_mission_count,
            "MISSION_ITEM_INT": self._on_mission_item_int,
            "MISSION_ITEM": self._on_mission_item,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_REQUEST_INT": self._on_mission_request,
            "MISSION_REQUEST": self._on_mission_request,
            "MISSION_CLEAR_ALL": self._on_mission_clear_all,
            "MISSION_ACK": self._ignore,
            "TIMESYNC": self._on_timesync,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
        }
        self._unknown_types: set[str] = set()
        self._geodetic_cache: tuple[Vec3, GeoPoint] | None = None

    # ================================================================ derived state
    @property
    def state(self) -> VehicleState:
        return self.kin.state

    def ready(self, now_s: float) -> bool:
        """The position estimate exists (the readiness delay has passed)."""
        return now_s - self.boot_s >= self.ready_after_s

    def prearm_ok(self, now_s: float) -> bool:
        """The pre-arm checks pass (SYS_STATUS PREARM_CHECK healthy). ArduPilot: some 18 s before
        the EKF's absolute position (measured); PX4: with the position estimate."""
        passed = now_s - self.boot_s >= self.prearm_after_s
        return passed and (self.personality.name != "px4" or self.ready(now_s))

    def time_boot_ms(self, now_s: float) -> int:
        return max(0, int((now_s - self.boot_s) * 1000.0)) & 0xFFFFFFFF

    def _limits_from_params(self) -> KinematicLimits:
        base = self.config.limits
        p = self.params
        if self.personality.name == "px4":
            return replace(
                base,
                max_speed_xy_m_s=p["MPC_XY_VEL_MAX"] or base.max_speed_xy_m_s,
                max_speed_up_m_s=p["MPC_Z_VEL_MAX_UP"],
                max_speed_down_m_s=p["MPC_Z_VEL_MAX_DN"],
            )
        return replace(
            base,
            max_speed_xy_m_s=p["WPNAV_SPEED"] / 100.0,
            max_speed_up_m_s=p["WPNAV_SPEED_UP"] / 100.0,
            max_speed_down_m_s=p["WPNAV_SPEED_DN"] / 100.0,
        )

    def _p(self, px4_name: str, ardupilot_name: str, ardupilot_scale: float = 1.0) -> float:
        if self.personality.name == "px4":
            return self.params[px4_name]
        return self.params[ardupilot_name] * ardupilot_scale

    def battery_capacity_mah(self) -> float:
        return self._p("BAT1_CAPACITY", "BATT_CAPACITY")

    def battery_remaining(self) -> float:
        capacity = self.battery_capacity_mah()
        if capacity <= 0.0:
            return 1.0
        return max(0.0, 1.0 - self.consumed_mah / capacity)

    def battery_voltage_v(self) -> float:
        return 4.0 * (3.3 + 0.9 * self.battery_remaining())

    def battery_current_a(self) -> float:
        if not self.armed:
            return 0.5
        s = self.state
        if s.on_ground:
            return 3.0
        return 15.0 + 0.8 * math.hypot(s.vn_m_s, s.ve_m_s)

    # ================================================================ inbound messages
    def handle(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        """Messages answering `msg` (to be sent back to its sender). Never raises."""
        target_system = getattr(msg, "target_system", None)
        if target_system is not None and target_system not in (0, self.sysid):
            self.counters.wrong_target += 1
            self._badlog.warning(
                "target", time.monotonic(), "ignored %s for system %s (I am %s)", msg.get_type(),
                target_system, self.sysid,
            )
            return []
        target_component = getattr(msg, "target_component", None)
        if target_component is not None and target_component not in (0, self.compid):
            self.counters.wrong_target += 1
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
            self.counters.handler_errors += 1
            self._badlog.warning(
                "handler", time.monotonic(), "handler for %s raised %r", msg.get_type(), exc
            )
            _log.debug("handler raised", exc_info=True)
            return []

    def _ignore(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return []

    def _on_heartbeat(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return []

    def _on_timesync(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        if msg.tc1 != 0:
            return []  # an answer to a request of ours; we send none
        now_ns = int((now_s - self.boot_s) * 1e9)
        return [_M.MAVLink_timesync_message(now_ns, msg.ts1)]

    # ---------------------------------------------------------------- commands
    def _on_command_long(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)
        return self._command(msg, int(msg.command), params, int(msg.confirmation), now_s,
                             is_int=False)

    def _on_command_int(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                  msg.z)
        return self._command(msg, int(msg.command), params, 0, now_s, is_int=True)

    def _command(self, msg: MAVLinkMessage, command: int, params: tuple[float, ...],
                 confirmation: int, now_s: float, is_int: bool) -> list[MAVLinkMessage]:
        # Every COMMAND_LONG is executed, retries (confirmation > 0) included: neither PX4
        # (Commander::handle_command) nor ArduPilot (GCS_MAVLINK::handle_command_long) looks at
        # the confirmation field or remembers earlier commands.
        del confirmation
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        self.counters.commands_executed += 1
        extra: list[MAVLinkMessage] = []
        result = self._execute(command, params, now_s, is_int, extra)
        ack = self._ack(command, int(result), src_sys, src_comp)
        if (command == _M.MAV_CMD_DO_SET_MODE and self.personality.name == "px4"
                and self.config.px4_set_mode_double_ack):
            return [self._ack(command, Refusal.ACCEPTED, src_sys, src_comp), ack, *extra]
        return [ack, *extra]

    def _ack(self, command: int, result: int, sysid: int, compid: int) -> MAVLinkMessage:
        return _M.MAVLink_command_ack_message(command, result, 0, 0, sysid, compid)

    def _execute(self, command: int, p: tuple[float, ...], now_s: float, is_int: bool,
                 extra: list[MAVLinkMessage]) -> Refusal:
        if command == _M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(p, now_s, extra)
        if command == _M.MAV_CMD_DO_SET_MODE:
            return self._cmd_set_mode(p[0], p[1], p[2], now_s, extra)
        if command == _M.MAV_CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p[6], now_s, extra)
        if command == _M.MAV_CMD_NAV_LAND:
            return self._switch_mode(self.personality.mode_by_name(self.personality.land_mode),
                                     now_s, extra)
        if command == _M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._switch_mode(self.personality.mode_by_name(self.personality.rtl_mode),
                                     now_s, extra)
        if command == _M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._cmd_message_interval(p[0], p[1], now_s)
        if command == _M.MAV_CMD_REQUEST_MESSAGE:
            return self._cmd_request_message(p[0], now_s, extra)
        if command == _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            extra.append(self._build(_M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now_s))
            return Refusal.ACCEPTED
        if command == _M.MAV_CMD_GET_HOME_POSITION:
            return self._cmd_request_message(_M.MAVLINK_MSG_ID_HOME_POSITION, now_s, extra)
        return Refusal.UNSUPPORTED

    def _statustext(self, text: str, severity: int = _M.MAV_SEVERITY_INFO) -> MAVLinkMessage:
        return _M.MAVLink_statustext_message(severity, text[:50].encode("ascii", "replace"))

    def _cmd_arm(self, p: tuple[float, ...], now_s: float,
                 extra: list[MAVLinkMessage]) -> Refusal:
        arm = p[0]
        magic = round(p[1]) if math.isfinite(p[1]) else 0
        pers = self.personality
        if arm not in (0.0, 1.0):
            return Refusal.DENIED
        if arm == 1.0:
            if self.armed:
                return Refusal.ACCEPTED
            if magic != pers.force_arm_magic:
                if not self.prearm_ok(now_s) or (pers.name == "px4" and not self.ready(now_s)):
                    extra.append(self._statustext(self._prearm_reason(), _M.MAV_SEVERITY_CRITICAL))
                    return self.personality.arm_refused_result
                if not self.mode.armable:
                    extra.append(self._statustext(f"Arming denied in {self.mode.name}",
                                                  _M.MAV_SEVERITY_CRITICAL))
                    return self.personality.arm_refused_result
                if (self.personality.name == "px4" and self.mode.name == "OFFBOARD"
                        and not self.offboard_available(now_s)):
                    # modeCheck.cpp: mode_req_offboard_signal fails the arming check
                    extra.append(self._statustext("Arming denied: No offboard signal",
                                                  _M.MAV_SEVERITY_CRITICAL))
                    return self.personality.arm_refused_result
                if self.battery_remaining() <= 0.0:
                    extra.append(self._statustext("Arming denied: battery empty",
                                                  _M.MAV_SEVERITY_CRITICAL))
                    return self.personality.arm_refused_result
            if pers.name == "ardupilot" and self.mode.needs_position and not self.ready(now_s):
                # AP_Arming_Copter::mandatory_position_checks, run even when arming is forced
                extra.append(self._statustext("Arm: Need Position Estimate",
                                              _M.MAV_SEVERITY_CRITICAL))
                return Refusal.FAILED
            self._set_armed(True, now_s)
            return Refusal.ACCEPTED
        if not self.armed:
            return Refusal.ACCEPTED
        if not self.state.landed and magic != FORCE_DISARM_MAGIC:
            extra.append(self._statustext("Disarming denied: not landed",
                                          _M.MAV_SEVERITY_CRITICAL))
            return Refusal.DENIED if self.personality.name == "px4" else Refusal.FAILED
        self._set_armed(False, now_s)
        return Refusal.ACCEPTED

    def _prearm_reason(self) -> str:
        if self.personality.name == "px4":
            return "Preflight Fail: no valid position estimate"
        return "PreArm: EKF3 waiting for GPS config data"

    def _set_armed(self, armed: bool, now_s: float) -> None:
        self.armed = armed
        self.armed_s = now_s
        self.flown_since_arm = False
        self.landed_since_s = now_s if self.state.landed else None
        self.low_battery_latched = False if armed else self.low_battery_latched
        if armed:
            self.hold_target = self.state.position_ned_m
            self.hold_yaw_rad = self.state.yaw_rad
            # home is reset to the current position at arming (PX4 Commander: set_home_position
            # on arming; ArduCopter AP_Arming_Copter::arm: set_home_to_current_location)
            self.home_ned = self.state.position_ned_m
            if self.personality.name == "ardupilot":
                self._announce_origin_and_home(now_s)
        else:
            self.setpoint = None
            self.guided_takeoff_down_m = None
        _log.info("%s", "armed" if armed else "disarmed")

    def _cmd_set_mode(self, base: float, custom_main: float, custom_sub: float, now_s: float,
                      extra: list[MAVLinkMessage]) -> Refusal:
        if not _finite(base, custom_main, custom_sub):
            return Refusal.DENIED
        if self.personality.name == "px4":
            return self._px4_set_mode(int(base), int(custom_main), int(custom_sub), now_s, extra)
        if not int(base) & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Refusal.FAILED
        mode = self.personality.mode_by_custom(int(custom_main))
        if mode is None:
            return Refusal.FAILED
        return self._switch_mode(mode, now_s, extra)

    def _px4_set_mode(self, base: int, main: int, sub: int, now_s: float,
                      extra: list[MAVLinkMessage]) -> Refusal:
        """PX4's DO_SET_MODE decoding (Commander::handle_command): an unknown main mode changes
        nothing and is ACCEPTED, an unknown AUTO sub-mode is TEMPORARILY_REJECTED, AUTO alone is
        AUTO.MISSION, and without CUSTOM_MODE_ENABLED the base-mode flags choose."""
        if base & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if main == 4 and sub == 0:
                sub = 4  # AUTO without a sub-mode: AUTO.MISSION
            custom = (main << 16) | (sub << 24) if main == 4 else main << 16
            found = self.personality.mode_by_custom(custom)
            if found is None:
                return Refusal.TEMPORARILY_REJECTED if main == 4 else Refusal.ACCEPTED
            mode = found
        elif base & _M.MAV_MODE_FLAG_AUTO_ENABLED:
            mode = self.personality.mode_by_name("AUTO.MISSION")
        elif base & _M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
            name = ("POSCTL" if base & _M.MAV_MODE_FLAG_GUIDED_ENABLED else
                    "STABILIZED" if base & _M.MAV_MODE_FLAG_STABILIZE_ENABLED else "MANUAL")
            mode = self.personality.mode_by_name(name)
        else:
            return Refusal.ACCEPTED
        return self._switch_mode(mode, now_s, extra)

    def _on_set_mode(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        """SET_MODE (message 11). PX4 turns it into a DO_SET_MODE command, so its answer is a
        COMMAND_ACK for command 176 (mavlink_receiver.cpp handle_message_set_mode); ArduPilot
        answers with COMMAND_ACK(command = 11) (GCS_Common.cpp handle_set_mode)."""
        extra: list[MAVLinkMessage] = []
        base, custom = int(msg.base_mode), int(msg.custom_mode)
        if self.personality.name == "px4":
            command = _M.MAV_CMD_DO_SET_MODE
            result = self._px4_set_mode(base, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF,
                                        now_s, extra)
        else:
            command = _M.MAVLINK_MSG_ID_SET_MODE
            result = self._cmd_set_mode(float(base), float(custom), 0.0, now_s, extra)
        self.counters.commands_executed += 1
        ack = self._ack(command, int(result), msg.get_srcSystem(), msg.get_srcComponent())
        return [ack, *extra]

    def offboard_available(self, now_s: float) -> bool:
        """PX4's offboard signal (OffboardChecks, offboardCheck.cpp): one valid setpoint newer
        than COM_OF_LOSS_T, and the local position/velocity it needs is valid."""
        last = self.last_setpoint_s
        return (last is not None and now_s < last + self.params["COM_OF_LOSS_T"]
                and self.ready(now_s))

    def _switch_mode(self, mode: FlightMode, now_s: float,
                     extra: list[MAVLinkMessage]) -> Refusal:
        """A commanded mode change. Both autopilots accept any mode while disarmed and check it
        at arming (PX4 UserModeIntention::change "Always allow mode change while disarmed";
        ArduCopter Copter::set_mode ignore_checks = !motors->armed()); armed, the mode must
        be able to run (PX4 TEMPORARILY_REJECTED, ArduPilot FAILED)."""
        pers = self.personality
        refused = Refusal.TEMPORARILY_REJECTED if pers.name == "px4" else Refusal.FAILED
        if mode.behaviour is Behaviour.UNMODELLED:
            extra.append(self._statustext(f"{mode.name} is not modelled by the stub"))
            return refused
        if self.armed:
            if mode.needs_position and not self.ready(now_s):
                extra.append(self._statustext(f"{mode.name} refused: no position estimate",
                                              _M.MAV_SEVERITY_CRITICAL))
                return pers.not_ready_result
            if (pers.name == "px4" and mode.name == "OFFBOARD"
                    and not self.offboard_available(now_s)):
                extra.append(self._statustext("Switching to Offboard is currently not available",
                                              _M.MAV_SEVERITY_CRITICAL))
                return Refusal.TEMPORARILY_REJECTED
        if mode is self.mode:
            return Refusal.ACCEPTED
        self._enter_mode(mode, now_s, "command")
        return Refusal.ACCEPTED

    def _enter_mode(self, mode: FlightMode, now_s: float, reason: str) -> None:
        s = self.state
        previous = self.mode
        self.mode = mode
        self.hold_target = self._stopping_point()
        self.hold_yaw_rad = s.yaw_rad
        if mode.behaviour is Behaviour.EXTERNAL:
            self.guided_stopped = False
            if self.personality.name == "ardupilot":
                self.setpoint = None  # GUIDED starts by holding where it is
        if mode.behaviour is not Behaviour.EXTERNAL:
            self.guided_takeoff_down_m = None
        if mode.behaviour is Behaviour.RTL:
            rtl_alt_m = self._p("RTL_RETURN_ALT", "RTL_ALT", 0.01)
            self.rtl_height_m = max(self.height_above_home_m(), rtl_alt_m)
            home_n, home_e, _ = self.home_ned
            near = math.hypot(s.north_m - home_n, s.east_m - home_e) < 1.0
            self.rtl_phase = "land" if near else "climb"
            self.land_point = (s.north_m, s.east_m) if near else (home_n, home_e)
        if mode.behaviour is Behaviour.LAND:
            self.land_point = (s.north_m, s.east_m)
        if mode.behaviour is Behaviour.TAKEOFF:
            self.takeoff_down_m = self.home_ned[2] - self.params["MIS_TAKEOFF_ALT"]
        _log.info("mode %s -> %s (%s)", previous.name, mode.name, reason)

    def _stopping_point(self) -> Vec3:
        """Where the vehicle comes to rest if it brakes now (the hold point of a hold)."""
        s = self.state
        if s.on_ground:
            return (s.north_m, s.east_m, 0.0)
        lim = self.kin.limits
        speed = math.sqrt(s.vn_m_s**2 + s.ve_m_s**2 + s.vd_m_s**2)
        lead_s = lim.velocity_tau_s + speed / (2.0 * lim.max_accel_m_s2)
        return (s.north_m + s.vn_m_s * lead_s, s.east_m + s.ve_m_s * lead_s,
                min(0.0, s.down_m + s.vd_m_s * lead_s))

    def _cmd_takeoff(self, alt_param: float, now_s: float,
                     extra: list[MAVLinkMessage]) -> Refusal:
        pers = self.personality
        if pers.name == "px4":
            # Commander: NAV_TAKEOFF is a switch to AUTO.TAKEOFF, so it follows the mode rules
            # (accepted while disarmed; the climb starts once armed).
            if math.isfinite(alt_param):
                height_m = alt_param - self.home_point().alt_m  # PX4: param7 is AMSL
            else:
                height_m = self.params["MIS_TAKEOFF_ALT"]
            if not 0.5 <= height_m <= 500.0:
                return Refusal.DENIED
            assert pers.takeoff_mode is not None
            result = self._switch_mode(pers.mode_by_name(pers.takeoff_mode), now_s, extra)
            if result is Refusal.ACCEPTED:
                self.takeoff_down_m = self.home_ned[2] - height_m
            return result
        if not self.ready(now_s):
            return pers.not_ready_result
        if not self.armed:
            extra.append(self._statustext("Takeoff refused: disarmed", _M.MAV_SEVERITY_CRITICAL))
            return Refusal.FAILED
        # ArduPilot: GUIDED only, from the ground, param7 is the height above home
        if self.mode.name != "GUIDED":
            extra.append(self._statustext("Takeoff refused: mode not GUIDED",
                                          _M.MAV_SEVERITY_CRITICAL))
            return Refusal.FAILED
        if not self.state.on_ground:
            return Refusal.FAILED
        if not (math.isfinite(alt_param) and 0.5 <= alt_param <= 500.0):
            return Refusal.FAILED
        self.guided_takeoff_down_m = self.home_ned[2] - alt_param  # above home
        self.setpoint = None
        return Refusal.ACCEPTED

    def _cmd_message_interval(self, msg_id_f: float, interval_us: float, now_s: float) -> Refusal:
        if not _finite(msg_id_f, interval_us):
            return Refusal.DENIED
        msg_id = int(msg_id_f)
        if msg_id not in STREAMABLE:
            return Refusal.UNSUPPORTED
        if interval_us < -1:
            return Refusal.DENIED
        if interval_us == -1:
            self._intervals_s.pop(msg_id, None)
            self._next_due_s.pop(msg_id, None)
        elif interval_us == 0:
            default_hz = self.personality.default_rates_hz.get(msg_id)
            if default_hz is None:
                self._intervals_s.pop(msg_id, None)
            else:
                self._intervals_s[msg_id] = 1.0 / default_hz
                self._next_due_s[msg_id] = now_s
        else:
            self._intervals_s[msg_id] = max(interval_us * 1e-6, 0.001)
            self._next_due_s[msg_id] = now_s
        return Refusal.ACCEPTED

    def _cmd_request_message(self, msg_id_f: float, now_s: float,
                             extra: list[MAVLinkMessage]) -> Refusal:
        if not math.isfinite(msg_id_f):
            return Refusal.DENIED
        msg_id = int(msg_id_f)
        if msg_id not in REQUESTABLE:
            return Refusal.UNSUPPORTED
        if msg_id in _NEEDS_ESTIMATE and not self.ready(now_s):
            return Refusal.TEMPORARILY_REJECTED
        extra.append(self._build(msg_id, now_s))
        return Refusal.ACCEPTED

    def _on_request_data_stream(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        from sim_vehicle_stub.personality import ARDUPILOT_STREAM_GROUPS

        if self.personality.name != "ardupilot":
            return []
        stream_id = int(msg.req_stream_id)
        groups = (
            list(ARDUPILOT_STREAM_GROUPS) if stream_id == _M.MAV_DATA_STREAM_ALL else [stream_id]
        )
        rate_hz = float(msg.req_message_rate)
        for group in groups:
            for msg_id in ARDUPILOT_STREAM_GROUPS.get(group, ()):
                if msg.start_stop and rate_hz > 0:
                    self._intervals_s[msg_id] = 1.0 / rate_hz
                    self._next_due_s[msg_id] = now_s
                else:
                    self._intervals_s.pop(msg_id, None)
        return []

    # ---------------------------------------------------------------- setpoints
    def _on_position_target(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        parsed = self._parse_setpoint(msg)
        if isinstance(parsed, str):
            self.counters.setpoints_refused += 1
            self._badlog.warning("setpoint", time.monotonic(), "refused setpoint: %s", parsed)
            return []
        self.last_setpoint_s = now_s  # PX4: offboard_control_mode is published in any mode
        if self.mode.behaviour is not Behaviour.EXTERNAL or not self.armed:
            self.counters.setpoints_ignored += 1
            return []
        if self.personality.name == "ardupilot":
            # mode_guided.cpp: a new target switches the guided sub-mode (set_velaccel,
            # set_destination), which ends a take-off; landed, the sub-modes only keep the
            # vehicle on the ground (is_disarmed_or_landed -> make_safe_ground_handling)
            self.guided_takeoff_down_m = None
            if self.state.on_ground:
                self.counters.setpoints_ignored += 1
                return []
        command, is_velocity = parsed
        self.setpoint = _Setpoint(command, is_velocity, now_s)
        self.guided_stopped = False
        self.counters.setpoints_accepted += 1
        return []

    def _parse_setpoint(self, msg: MAVLinkMessage) -> tuple[MotionCommand, bool] | str:
        frame = int(msg.coordinate_frame)
        if frame not in (_M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_BODY_NED):
            return f"frame {frame} not supported (LOCAL_NED 1 or BODY_NED 8)"
        mask = int(msg.type_mask)
        use_pos = mask & _POS_BITS == 0
        use_vel = mask & _VEL_BITS == 0
        if mask & _POS_BITS not in (0, _POS_BITS) or mask & _VEL_BITS not in (0, _VEL_BITS):
            return f"type_mask {mask}: partial position or velocity axes"
        if mask & _ACC_BITS != _ACC_BITS or mask & _FORCE_BIT:
            return f"type_mask {mask}: acceleration/force targets not supported"
        if not use_pos and not use_vel:
            return f"type_mask {mask}: neither position nor velocity"
        use_yaw = mask & _YAW_BIT == 0
        use_yaw_rate = mask & _YAW_RATE_BIT == 0
        yaw = yaw_rate = None
        if use_yaw:
            if not (math.isfinite(msg.yaw) and abs(msg.yaw) <= MAX_SETPOINT_YAW_RAD):
                return f"yaw {msg.yaw} non-finite or out of range"
            yaw = float(msg.yaw)
        if use_yaw_rate:
            if not (math.isfinite(msg.yaw_rate)
                    and abs(msg.yaw_rate) <= MAX_SETPOINT_YAW_RATE_RAD_S):
                return f"yaw_rate {msg.yaw_rate} non-finite or out of range"
            yaw_rate = float(msg.yaw_rate)
        s = self.state
        cos_y, sin_y = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        body = frame == _M.MAV_FRAME_BODY_NED
        if use_pos:
            x, y, z = float(msg.x), float(msg.y), float(msg.z)
            if not _finite(x, y, z) or max(abs(x), abs(y), abs(z)) > MAX_SETPOINT_DISTANCE_M:
                return f"position ({x}, {y}, {z}) non-finite or out of range"
            if body:  # BODY_NED position: an offset from here, rotated by the heading
                x, y, z = (s.north_m + x * cos_y - y * sin_y, s.east_m + x * sin_y + y * cos_y,
                           s.down_m + z)
            if body and yaw is not None:
                yaw = wrap_pi(s.yaw_rad + yaw)
            return MotionCommand(position_ned_m=(x, y, z), yaw_rad=yaw,
                                 yaw_rate_rad_s=yaw_rate), False
        vx, vy, vz = float(msg.vx), float(msg.vy), float(msg.vz)
        if not _finite(vx, vy, vz) or math.sqrt(vx * vx + vy * vy + vz * vz) > (
                MAX_SETPOINT_SPEED_M_S):
            return f"velocity ({vx}, {vy}, {vz}) non-finite or out of range"
        if body:
            vx, vy = vx * cos_y - vy * sin_y, vx * sin_y + vy * cos_y
        return MotionCommand(velocity_ned_m_s=(vx, vy, vz), yaw_rad=yaw,
                             yaw_rate_rad_s=yaw_rate), True

    # ---------------------------------------------------------------- parameters
    def _param_value(self, name: str) -> MAVLinkMessage:
        spec = self.params.spec(name)
        return _M.MAVLink_param_value_message(
            name.encode("ascii"), self.params.encode(name), int(spec.ptype), len(self.params),
            self.params.index_of(name),
        )

    def _on_param_request_list(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return [self._param_value(name) for name in self.params.names()]

    def _on_param_request_read(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        name = self.params.lookup(msg.param_id, int(msg.param_index))
        return [self._param_value(name)] if name is not None else []

    def _on_param_set(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        name = self.params.lookup(msg.param_id, -1)
        if name is None:
            self._badlog.warning("param", time.monotonic(), "PARAM_SET of unknown %r", msg.param_id)
            return []
        if name != "SYSID_THISMAV":
            value = self.params.decode(name, float(msg.param_value), int(msg.param_type))
            if self.params.set(name, value):
                self.kin.limits = self._limits_from_params()
                _log.info("param %s = %s", name, self.params[name])
        return [self._param_value(name)]  # the value now in force (the old one if refused)

    # ---------------------------------------------------------------- missions
    def _on_mission_count(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return self.missions.handle_count(msg, msg.get_srcSystem(), msg.get_srcComponent(), now_s)

    def _on_mission_item_int(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return self.missions.handle_item(msg, msg.get_srcSystem(), msg.get_srcComponent(), now_s,
                                         is_int=True)

    def _on_mission_item(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return self.missions.handle_item(msg, msg.get_srcSystem(), msg.get_srcComponent(), now_s,
                                         is_int=False)

    def _on_mission_request_list(self, msg: MAVLinkMessage,
                                 now_s: float) -> list[MAVLinkMessage]:
        return self.missions.handle_request_list(msg, msg.get_srcSystem(), msg.get_srcComponent())

    def _on_mission_request(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return self.missions.handle_request(msg, msg.get_srcSystem(), msg.get_srcComponent())

    def _on_mission_clear_all(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        return self.missions.handle_clear(msg, msg.get_srcSystem(), msg.get_srcComponent())

    # ================================================================ time passing
    def step(self, now_s: float) -> list[MAVLinkMessage]:
        """Advance to now_s: timeouts, failsafes, physics. Returns messages for every peer."""
        dt_s = now_s - self.last_step_s
        if dt_s <= 0.0:
            return []
        self.last_step_s = now_s
        out: list[MAVLinkMessage] = []
        if not self._ready_announced and self.ready(now_s):
            self._ready_announced = True
            out.append(self._statustext("EKF position estimate ready (stub)"))
            self._announce_origin_and_home(now_s)
        out += self._broadcasts
        self._broadcasts = []
        out += self._mode_timeouts(now_s)
        command = self._motion_command(now_s)
        self.kin.step(command, dt_s, motors_on=self.armed)
        out += self._after_motion(now_s)
        self.consumed_mah += self.battery_current_a() * dt_s / 3.6
        out += self._battery_failsafe(now_s)
        out += self._fence_check(now_s)
        out += self._auto_disarm(now_s)
        out += self.missions.tick(now_s)
        self._update_gps_noise(dt_s)
        return out

    def _mode_timeouts(self, now_s: float) -> list[MAVLinkMessage]:
        if self.mode.behaviour is not Behaviour.EXTERNAL or not self.armed:
            return []
        sp = self.setpoint
        if self.personality.name == "px4":
            return self._px4_offboard_loss(now_s)
        if (sp is not None and sp.is_velocity and not self.guided_stopped
                and now_s - sp.time_s > self.params["GUID_TIMEOUT"]):
            self.guided_stopped = True
            self.hold_target = self._stopping_point()
            self.hold_yaw_rad = self.state.yaw_rad
            self.setpoint = None
            _log.info("GUIDED velocity target timed out: stopping")
        return []

    def _px4_offboard_loss(self, now_s: float) -> list[MAVLinkMessage]:
        """PX4's offboard-loss failsafe (failsafe.cpp fromOffboardLossActParam): once the signal
        is older than COM_OF_LOSS_T, the COM_OBL_RC_ACT action, PX4_FAILSAFE_REACTION_S later."""
        last = self.last_setpoint_s if self.last_setpoint_s is not None else self.armed_s
        if now_s < last + self.params["COM_OF_LOSS_T"] + PX4_FAILSAFE_REACTION_S:
            return []
        self.setpoint = None
        action = int(self.params["COM_OBL_RC_ACT"])
        target = PX4_OFFBOARD_LOSS_MODES.get(action, "AUTO.RTL")
        if target is None:
            self._set_armed(False, now_s)
            text = "Failsafe activated: no offboard signal, motors off"
        else:
            self._enter_mode(self.personality.mode_by_name(target), now_s,
                             "offboard signal lost")
            text = f"Failsafe activated: no offboard signal, {target}"
        return [self._statustext(text, _M.MAV_SEVERITY_CRITICAL)]

    def _land_command(self, north_m: float, east_m: float) -> MotionCommand:
        s = self.state
        slow_below_m = self._p("MPC_LAND_ALT1", "LAND_ALT_LOW", 0.01)
        slow_m_s = self._p("MPC_LAND_SPEED", "LAND_SPEED", 0.01)
        speed = slow_m_s if s.height_m <= slow_below_m else self.kin.limits.max_speed_down_m_s
        gain = self.kin.limits.position_gain_1_s
        vn, ve = gain * (north_m - s.north_m), gain * (east_m - s.east_m)
        return MotionCommand(velocity_ned_m_s=(vn, ve, speed), yaw_rad=self.hold_yaw_rad)

    def _hold_command(self) -> MotionCommand:
        return MotionCommand(position_ned_m=self.hold_target, yaw_rad=self.hold_yaw_rad)

    def _motion_command(self, now_s: float) -> MotionCommand:
        if not self.armed:
            return HOVER
        s = self.state
        behaviour = self.mode.behaviour
        if behaviour is Behaviour.HOLD:
            if s.on_ground:
                return HOVER  # armed on the ground without a takeoff: stays there
            return self._hold_command()
        if behaviour is Behaviour.EXTERNAL:
            if self.guided_takeoff_down_m is not None:
                n, e, _ = self.hold_target
                return MotionCommand(position_ned_m=(n, e, self.guided_takeoff_down_m),
                                     yaw_rad=self.hold_yaw_rad)
            if self.setpoint is not None:
                return self.setpoint.command
            return HOVER if s.on_ground else self._hold_command()
        if behaviour is Behaviour.TAKEOFF:
            n, e, _ = self.hold_target
            down = (self.takeoff_down_m if self.takeoff_down_m is not None
                    else -self.params["MIS_TAKEOFF_ALT"])
            return MotionCommand(position_ned_m=(n, e, down), yaw_rad=self.hold_yaw_rad)
        if behaviour is Behaviour.LAND:
            return self._land_command(*self.land_point)
        if behaviour is Behaviour.RTL:
            if self.rtl_phase == "climb":
                return MotionCommand(position_ned_m=(s.north_m, s.east_m, self._rtl_down_m()),
                                     yaw_rad=self.hold_yaw_rad)
            if self.rtl_phase == "return":
                cruise = self._p("MPC_XY_CRUISE", "WPNAV_SPEED", 0.01)
                home_n, home_e, _ = self.home_ned
                return MotionCommand(position_ned_m=(home_n, home_e, self._rtl_down_m()),
                                     speed_xy_m_s=cruise, yaw_rad=self.hold_yaw_rad)
            return self._land_command(*self.land_point)
        return HOVER

    def _after_motion(self, now_s: float) -> list[MAVLinkMessage]:
        s = self.state
        if not s.on_ground:
            self.flown_since_arm = self.flown_since_arm or self.armed
        behaviour = self.mode.behaviour
        if (behaviour is Behaviour.TAKEOFF and self.takeoff_down_m is not None
                and abs(s.down_m - self.takeoff_down_m) < TARGET_REACHED_M):
            self._enter_mode(self.personality.mode_by_name(self.personality.hold_mode),
                             now_s, "takeoff complete")
            self.takeoff_down_m = None
        if behaviour is Behaviour.EXTERNAL and self.guided_takeoff_down_m is not None and abs(
                s.down_m - self.guided_takeoff_down_m) < TARGET_REACHED_M:
            self.hold_target = s.position_ned_m
            self.guided_takeoff_down_m = None
            _log.info("GUIDED takeoff complete")
        if behaviour is Behaviour.RTL:
            home_n, home_e, _ = self.home_ned
            if self.rtl_phase == "climb" and (
                    self.height_above_home_m() >= self.rtl_height_m - TARGET_REACHED_M):
                self.rtl_phase = "return"
            elif self.rtl_phase == "return" and math.hypot(s.north_m - home_n,
                                                         s.east_m - home_e) < 0.5:
                self.rtl_phase = "land"
                self.land_point = (home_n, home_e)
        return []

    def _battery_failsafe(self, now_s: float) -> list[MAVLinkMessage]:
        if self.low_battery_latched or not self.armed or self.state.on_ground:
            return []
        if self.personality.name == "px4":
            if self.params["COM_LOW_BAT_ACT"] == 0:
                return []
            low = self.battery_remaining() <= self.params["BAT_CRIT_THR"]
            action = "rtl"
        else:
            remaining_mah = self.battery_capacity_mah() - self.consumed_mah
            low = (self.params["BATT_LOW_MAH"] > 0
                   and remaining_mah <= self.params["BATT_LOW_MAH"])
            act = int(self.params["BATT_FS_LOW_ACT"])
            action = {1: "land", 2: "rtl"}.get(act, "none")
        if not low:
            return []
        self.low_battery_latched = True
        out = [self._statustext("Battery low: failsafe", _M.MAV_SEVERITY_CRITICAL)]
        if action == "rtl" and self.mode.behaviour not in (Behaviour.RTL, Behaviour.LAND):
            self._enter_mode(self.personality.mode_by_name(self.personality.rtl_mode), now_s,
                             "low battery")
        elif action == "land" and self.mode.behaviour is not Behaviour.LAND:
            self._enter_mode(self.personality.mode_by_name(self.personality.land_mode), now_s,
                             "low battery")
        return out

    def fence_enabled(self) -> bool:
        if self.missions.fence.empty:
            return False
        if self.personality.name == "px4":
            return self.params["GF_ACTION"] != 0
        return self.params["FENCE_ENABLE"] == 1

    def _fence_check(self, now_s: float) -> list[MAVLinkMessage]:
        if not self.fence_enabled() or not self.armed or self.state.on_ground:
            self.fence_breached = False
            return []
        s = self.state
        east, north, _ = ned_to_enu(s.north_m, s.east_m, s.down_m)
        inside = self.missions.fence.contains(east, north)
        if inside:
            self.fence_breached = False
            return []
        if self.fence_breached:
            return []
        self.fence_breached = True
        pers = self.personality
        if pers.name == "px4":
            action = {2: "hold", 3: "rtl", 5: "land"}.get(int(self.params["GF_ACTION"]), "warn")
        else:
            action = {1: "rtl", 2: "land"}.get(int(self.params["FENCE_ACTION"]), "warn")
        target = {"hold": pers.hold_mode, "rtl": pers.rtl_mode, "land": pers.land_mode}.get(action)
        if target is not None and self.mode.name != target:
            self._enter_mode(pers.mode_by_name(target), now_s, "fence breach")
        return [self._statustext(f"Geofence breached: {action}", _M.MAV_SEVERITY_CRITICAL)]

    def _auto_disarm(self, now_s: float) -> list[MAVLinkMessage]:
        if not self.armed:
            return []
        s = self.state
        if not s.landed:
            self.landed_since_s = None
            return []
        if self.landed_since_s is None:
            self.landed_since_s = now_s
        on_ground_s = now_s - self.landed_since_s
        if self.personality.name == "px4":
            delay = self.params["COM_DISARM_LAND" if self.flown_since_arm else "COM_DISARM_PRFLT"]
        elif self.mode.behaviour in (Behaviour.LAND, Behaviour.RTL) and self.flown_since_arm:
            delay = LAND_DISARM_DELAY_ARDUPILOT_S
        else:
            delay = self.params["DISARM_DELAY"]
        if delay <= 0 or on_ground_s < delay:
            return []
        if self.mode.behaviour is Behaviour.EXTERNAL and self.guided_takeoff_down_m is not None:
            return []
        self._set_armed(False, now_s)
        return [self._statustext("Disarmed on the ground")]

    def _update_gps_noise(self, dt_s: float) -> None:
        sigma = self.config.gps_noise_m
        if sigma <= 0.0:
            return
        decay = math.exp(-dt_s / 2.0)
        spread = sigma * math.sqrt(1.0 - decay * decay)
        n, e, d = self._gps_offset
        self._gps_offset = (
            decay * n + spread * self._gps_rng.gauss(),
            decay * e + spread * self._gps_rng.gauss(),
            decay * d + 1.5 * spread * self._gps_rng.gauss(),
        )

    # ================================================================ telemetry
    def stream_interval_s(self, msg_id: int) -> float | None:
        """The current interval of a stream, None when it is off."""
        return self._intervals_s.get(msg_id)

    def telemetry_due(self, now_s: float) -> list[MAVLinkMessage]:
        """Every stream message due at now_s (a few per stream at most, to catch up a stall)."""
        out: list[MAVLinkMessage] = []
        ready = self.ready(now_s)
        for msg_id, interval_s in list(self._intervals_s.items()):
            due = self._next_due_s.get(msg_id, now_s)
            if due > now_s:
                continue
            count = 0
            while due <= now_s and count < MAX_CATCH_UP:
                due += interval_s
                count += 1
            if due <= now_s:  # too far behind: skip the rest, and count them
                self.counters.telemetry_skipped += int((now_s - due) // interval_s) + 1
                due = now_s + interval_s
            self._next_due_s[msg_id] = due
            if msg_id in _NEEDS_ESTIMATE and not ready:
                continue
            if msg_id == _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN and self.personality.name == "px4":
                continue  # PX4's stream sends only when the origin changes (announced above)
            if msg_id == _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT and self.personality.name != (
                    "ardupilot"):
                continue
            message = self._build(msg_id, now_s)
            out.extend([message] * count)
            self.counters.telemetry_sent += count
        return out

    def next_due_s(self) -> float:
        """When the next stream message falls due."""
        return min(self._next_due_s.values(), default=self.last_step_s + 1.0)

    def _build(self, msg_id: int, now_s: float) -> MAVLinkMessage:
        builder = _BUILDERS[msg_id]
        return builder(self, now_s)

    def base_mode(self) -> int:
        flags = _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode.behaviour is not Behaviour.HOLD or self.mode.needs_position:
            flags |= _M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            flags |= _M.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def heartbeat(self, now_s: float) -> MAVLinkMessage:
        status = _M.MAV_STATE_ACTIVE if self.armed else _M.MAV_STATE_STANDBY
        if self.low_battery_latched:
            status = _M.MAV_STATE_CRITICAL
        return _M.MAVLink_heartbeat_message(
            _M.MAV_TYPE_QUADROTOR, self.personality.mav_autopilot, self.base_mode(),
            self.mode.custom_mode, status, 3,
        )

    def sys_status(self, now_s: float) -> MAVLinkMessage:
        sensors = (
            _M.MAV_SYS_STATUS_SENSOR_3D_GYRO | _M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | _M.MAV_SYS_STATUS_SENSOR_3D_MAG | _M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | _M.MAV_SYS_STATUS_SENSOR_GPS | _M.MAV_SYS_STATUS_AHRS
            | _M.MAV_SYS_STATUS_SENSOR_BATTERY | _M.MAV_SYS_STATUS_PREARM_CHECK
        )
        health = sensors
        if not self.ready(now_s):
            health &= ~(_M.MAV_SYS_STATUS_SENSOR_GPS | _M.MAV_SYS_STATUS_AHRS)
        if not self.prearm_ok(now_s):
            health &= ~_M.MAV_SYS_STATUS_PREARM_CHECK
        if self.low_battery_latched:
            health &= ~_M.MAV_SYS_STATUS_SENSOR_BATTERY
        return _M.MAVLink_sys_status_message(
            sensors, sensors, health, 200, int(self.battery_voltage_v() * 1000),
            int(self.battery_current_a() * 100), round(self.battery_remaining() * 100),
            0, 0, 0, 0, 0, 0,
        )

    def extended_sys_state(self, now_s: float) -> MAVLinkMessage:
        s = self.state
        if s.landed:
            landed = _M.MAV_LANDED_STATE_ON_GROUND
        elif self.mode.behaviour is Behaviour.LAND or (
                self.mode.behaviour is Behaviour.RTL and self.rtl_phase == "land"):
            landed = _M.MAV_LANDED_STATE_LANDING
        elif self.mode.behaviour is Behaviour.TAKEOFF or self.guided_takeoff_down_m is not None:
            landed = _M.MAV_LANDED_STATE_TAKEOFF
        else:
            landed = _M.MAV_LANDED_STATE_IN_AIR
        return _M.MAVLink_extended_sys_state_message(_M.MAV_VTOL_STATE_MC, landed)

    def _geodetic(self, north_m: float, east_m: float, down_m: float) -> GeoPoint:
        """The geodetic point of a local NED position about the EKF origin (the last answer is
        reused). The altitude is the origin's minus down, with no curvature term, as the
        autopilots compute it from their EKF's vertical position (a point on the tangent plane
        10 km away would otherwise read 8 m higher)."""
        key = (north_m, east_m, down_m)
        if self._geodetic_cache is not None and self._geodetic_cache[0] == key:
            return self._geodetic_cache[1]
        flat = self.plane.to_geodetic(east_m, north_m, 0.0)
        point = GeoPoint(flat.lat_deg, flat.lon_deg, self.origin.alt_m - down_m)
        self._geodetic_cache = (key, point)
        return point

    def _announce_origin_and_home(self, now_s: float) -> None:
        """The unasked sends when the origin or home is set. ArduPilot (AP_AHRS::set_home) sends
        HOME_POSITION and GPS_GLOBAL_ORIGIN to every link whenever home is set; PX4 sends
        GPS_GLOBAL_ORIGIN only when its EKF origin changes (streams/GPS_GLOBAL_ORIGIN.hpp)."""
        if self.personality.name == "ardupilot":
            self._broadcasts += [self.home_position(now_s), self.gps_global_origin(now_s)]
        elif _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN in self._intervals_s:
            self._broadcasts.append(self.gps_global_origin(now_s))

    def home_point(self) -> GeoPoint:
        """Home, geodetic (altitude above mean sea level, as --home gives the origin's)."""
        return self._geodetic(*self.home_ned)

    def height_above_home_m(self) -> float:
        return self.home_ned[2] - self.state.down_m

    def _rtl_down_m(self) -> float:
        return self.home_ned[2] - self.rtl_height_m

    def reported_position_ned_m(self) -> Vec3:
        s = self.state
        n, e, d = self._gps_offset
        return (s.north_m + n, s.east_m + e, s.down_m + d)

    def global_position_int(self, now_s: float) -> MAVLinkMessage:
        s = self.state
        n, e, d = self.reported_position_ned_m()
        point = self._geodetic(n, e, d)
        hdg = round(math.degrees(s.yaw_rad) * 100) % 36000
        return _M.MAVLink_global_position_int_message(
            self.time_boot_ms(now_s), round(point.lat_deg * 1e7),
            round(point.lon_deg * 1e7), round(point.alt_m * 1000),
            round((self.home_ned[2] - d) * 1000),
            round(s.vn_m_s * 100), round(s.ve_m_s * 100), round(s.vd_m_s * 100),
            hdg,
        )

    def local_position_ned(self, now_s: float) -> MAVLinkMessage:
        s = self.state
        n, e, d = self.reported_position_ned_m()
        return _M.MAVLink_local_position_ned_message(
            self.time_boot_ms(now_s), n, e, d, s.vn_m_s, s.ve_m_s, s.vd_m_s
        )

    def attitude(self, now_s: float) -> MAVLinkMessage:
        s = self.state
        return _M.MAVLink_attitude_message(
            self.time_boot_ms(now_s), 0.0, 0.0, s.yaw_rad, 0.0, 0.0, s.yaw_rate_rad_s
        )

    def home_position(self, now_s: float) -> MAVLinkMessage:
        """Home: latitude, longitude, altitude above mean sea level (mm), and x, y, z its
        position in the local frame about the EKF origin."""
        h = self.home_point()
        n, e, d = self.home_ned
        return _M.MAVLink_home_position_message(
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000),
            n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int((now_s - self.boot_s) * 1e6),
        )

    def gps_global_origin(self, now_s: float) -> MAVLinkMessage:
        """The EKF origin (altitude above mean sea level, mm)."""
        h = self.origin
        set_s = self.boot_s + self.ready_after_s  # when the EKF set it (PX4 ref_timestamp)
        return _M.MAVLink_gps_global_origin_message(
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000),
            int((set_s - self.boot_s) * 1e6),
        )

    def battery_status(self, now_s: float) -> MAVLinkMessage:
        cell_mv = int(self.battery_voltage_v() / 4.0 * 1000)
        voltages = [cell_mv] * 4 + [65535] * 6
        return _M.MAVLink_battery_status_message(
            0, _M.MAV_BATTERY_FUNCTION_ALL, _M.MAV_BATTERY_TYPE_LIPO, 2500, voltages,
            int(self.battery_current_a() * 100), int(self.consumed_mah), -1,
            round(self.battery_remaining() * 100),
        )

    def system_time(self, now_s: float) -> MAVLinkMessage:
        unix_us = int((_UNIX_EPOCH_AT_BOOT_S + (now_s - self.boot_s)) * 1e6)
        return _M.MAVLink_system_time_message(unix_us, self.time_boot_ms(now_s))

    def gps_raw_int(self, now_s: float) -> MAVLinkMessage:
        ready = self.ready(now_s)
        n, e, d = self.reported_position_ned_m()
        point = self._geodetic(n, e, d)
        s = self.state
        cog = round(math.degrees(math.atan2(s.ve_m_s, s.vn_m_s)) * 100) % 36000
        return _M.MAVLink_gps_raw_int_message(
            int((now_s - self.boot_s) * 1e6),
            _M.GPS_FIX_TYPE_3D_FIX if ready else _M.GPS_FIX_TYPE_NO_FIX,
            round(point.lat_deg * 1e7) if ready else 0,
            round(point.lon_deg * 1e7) if ready else 0,
            round(point.alt_m * 1000) if ready else 0,
            80 if ready else 9999, 120 if ready else 9999,
            round(math.hypot(s.vn_m_s, s.ve_m_s) * 100), cog, 12 if ready else 0,
        )

    def ekf_status_report(self, now_s: float) -> MAVLinkMessage:
        flags = _M.EKF_ATTITUDE
        if self.ready(now_s):
            flags |= (_M.EKF_VELOCITY_HORIZ | _M.EKF_VELOCITY_VERT | _M.EKF_POS_HORIZ_REL
                      | _M.EKF_POS_HORIZ_ABS | _M.EKF_POS_VERT_ABS | _M.EKF_PRED_POS_HORIZ_REL
                      | _M.EKF_PRED_POS_HORIZ_ABS)
        else:
            flags |= _M.EKF_UNINITIALIZED
        return _M.MAVLink_ekf_status_report_message(flags, 0.05, 0.05, 0.05, 0.05, 0.0)

    def autopilot_version(self, now_s: float) -> MAVLinkMessage:
        caps = (
            _M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | _M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | _M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | (_M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if self.personality.param_bytewise
               else _M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        )
        return _M.MAVLink_autopilot_version_message(
            caps, self.personality.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x5354_5542_0000_0000 | self.sysid,
        )

    # ================================================================ truth
    def truth(self, now_s: float) -> dict[str, object]:
        """The true state (no GPS noise) as a flat JSON-able record; see docs/stub.md."""
        s = self.state
        point = self._geodetic(s.north_m, s.east_m, s.down_m)
        return {
            "time_s": round(now_s - self.boot_s, 4),
            "sysid": self.sysid,
            "autopilot": self.personality.name,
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
            "mode": self.mode.name,
            "armed": self.armed,
            "landed": s.landed,
            "ready": self.ready(now_s),
            "battery_remaining": round(self.battery_remaining(), 5),
            "battery_v": round(self.battery_voltage_v(), 3),
            "fence_breached": self.fence_breached,
            "commands_executed": self.counters.commands_executed,
        }


_UNIX_EPOCH_AT_BOOT_S = time.time()  # SYSTEM_TIME: this plus the simulated time


_BUILDERS: dict[int, Callable[[VehicleCore, float], MAVLinkMessage]] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: VehicleCore.heartbeat,
    _M.MAVLINK_MSG_ID_SYS_STATUS: VehicleCore.sys_status,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: VehicleCore.extended_sys_state,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: VehicleCore.global_position_int,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: VehicleCore.local_position_ned,
    _M.MAVLINK_MSG_ID_ATTITUDE: VehicleCore.attitude,
    _M.MAVLINK_MSG_ID_HOME_POSITION: VehicleCore.home_position,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: VehicleCore.gps_global_origin,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS: VehicleCore.battery_status,
    _M.MAVLINK_MSG_ID_SYSTEM_TIME: VehicleCore.system_time,
    _M.MAVLINK_MSG_ID_GPS_RAW_INT: VehicleCore.gps_raw_int,
    _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: VehicleCore.ekf_status_report,
    _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: VehicleCore.autopilot_version,
}
