"""Modes and arming: COMPONENT_ARM_DISARM, DO_SET_MODE and SET_MODE (decoded as each autopilot
does), NAV_TAKEOFF, and what entering a mode sets up. The rules and their sources are in
docs/stub.md ("Readiness", "Commands", "Modes").
"""

from __future__ import annotations

import logging
import math

from sim_vehicle_stub.personality import Behaviour, FlightMode, Refusal
from sim_vehicle_stub.state import Vehicle, finite
from sim_vehicle_stub.telemetry import command_ack, statustext
from swarmcore.mavlink import MAVLinkMessage, mavlink2

_log = logging.getLogger("sim_vehicle_stub.vehicle")
_M = mavlink2
FORCE_DISARM_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that disarms in the air (both)


def cmd_arm(v: Vehicle, p: tuple[float, ...], now_s: float,
            extra: list[MAVLinkMessage]) -> Refusal:
    """COMPONENT_ARM_DISARM: the arming checks of the personality (docs/stub.md, "Readiness")."""
    arm = p[0]
    magic = round(p[1]) if math.isfinite(p[1]) else 0
    pers = v.personality
    if arm not in (0.0, 1.0):
        return Refusal.DENIED
    if arm == 1.0:
        if v.armed:
            return Refusal.ACCEPTED
        if magic != pers.force_arm_magic:
            if not v.prearm_ok(now_s) or (pers.name == "px4" and not v.ready(now_s)):
                extra.append(statustext(prearm_reason(v), _M.MAV_SEVERITY_CRITICAL))
                return v.personality.arm_refused_result
            if not v.mode.armable:
                # PX4 modeCheck.cpp checkArmingRequirement; AP_Arming_Copter::arm_checks
                text = ("Arming denied: Mode not suitable for arming" if pers.name == "px4"
                        else f"Arm: {v.mode.name} mode not armable")
                extra.append(statustext(text, _M.MAV_SEVERITY_CRITICAL))
                return v.personality.arm_refused_result
            if (v.personality.name == "px4" and v.mode.name == "OFFBOARD"
                    and not v.offboard_available(now_s)):
                # modeCheck.cpp: mode_req_offboard_signal fails the arming check
                extra.append(statustext("Arming denied: No offboard signal",
                                        _M.MAV_SEVERITY_CRITICAL))
                return v.personality.arm_refused_result
            if (pers.name == "ardupilot" and v.params["BATT_LOW_MAH"] > 0
                    and v.battery_capacity_mah() - v.consumed_mah <= v.params["BATT_LOW_MAH"]):
                # AP_BattMonitor_Backend::arming_checks: "low capacity failsafe" (a pre-arm
                # check: skipped when forced); cleared by MAV_CMD_BATTERY_RESET
                extra.append(statustext("PreArm: Battery 1 low capacity failsafe",
                                        _M.MAV_SEVERITY_CRITICAL))
                return v.personality.arm_refused_result
            if v.battery_remaining() <= 0.0:
                extra.append(statustext("Arming denied: battery empty",
                                        _M.MAV_SEVERITY_CRITICAL))
                return v.personality.arm_refused_result
        if pers.name == "ardupilot" and v.mode.needs_position and not v.ready(now_s):
            # AP_Arming_Copter::mandatory_position_checks, run even when arming is forced
            extra.append(statustext("Arm: Need Position Estimate",
                                    _M.MAV_SEVERITY_CRITICAL))
            return Refusal.FAILED
        set_armed(v, True, now_s)
        return Refusal.ACCEPTED
    if not v.armed:
        return Refusal.ACCEPTED
    if not v.state.landed and magic != FORCE_DISARM_MAGIC:
        extra.append(statustext("Disarming denied: not landed",
                                _M.MAV_SEVERITY_CRITICAL))
        return Refusal.DENIED if v.personality.name == "px4" else Refusal.FAILED
    set_armed(v, False, now_s)
    return Refusal.ACCEPTED


def prearm_reason(v: Vehicle) -> str:
    """The STATUSTEXT of a refused arming before the pre-arm checks pass."""
    if v.personality.name == "px4":
        return "Preflight Fail: no valid position estimate"
    return "PreArm: EKF3 waiting for GPS config data"


def set_armed(v: Vehicle, armed: bool, now_s: float) -> None:
    """Arm or disarm; arming resets home to the current position."""
    v.armed = armed
    v.armed_s = now_s
    v.flown_since_arm = False
    v.landed_since_s = now_s if v.state.landed else None
    v.low_battery_latched = False if armed else v.low_battery_latched
    if armed:
        v.hold_target = v.state.position_ned_m
        v.hold_yaw_rad = v.state.yaw_rad
        # home is reset to the current position at arming (PX4 Commander: set_home_position
        # on arming; ArduCopter AP_Arming_Copter::arm: set_home_to_current_location)
        v.home_ned = v.state.position_ned_m
        v.home_changed = True
        v.home_set_s = now_s
    else:
        v.setpoint = None
        v.guided_takeoff_down_m = None
    _log.info("%s", "armed" if armed else "disarmed")


def cmd_set_mode(v: Vehicle, base: float, custom_main: float, custom_sub: float, now_s: float,
                 extra: list[MAVLinkMessage]) -> Refusal:
    """DO_SET_MODE (and SET_MODE on ArduPilot): p1 base mode, p2/p3 the custom mode."""
    if not finite(base, custom_main, custom_sub):
        return Refusal.DENIED
    if v.personality.name == "px4":
        return px4_set_mode(v, int(base), int(custom_main), int(custom_sub), now_s, extra)
    if not int(base) & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return Refusal.FAILED
    mode = v.personality.mode_by_custom(int(custom_main))
    if mode is None:
        return Refusal.FAILED
    return switch_mode(v, mode, now_s, extra)


def px4_set_mode(v: Vehicle, base: int, main: int, sub: int, now_s: float,
                 extra: list[MAVLinkMessage]) -> Refusal:
    """PX4's DO_SET_MODE decoding (Commander::handle_command): an unknown main mode changes
    nothing and is ACCEPTED, an unknown AUTO sub-mode is TEMPORARILY_REJECTED, AUTO alone is
    AUTO.MISSION, and without CUSTOM_MODE_ENABLED the base-mode flags choose."""
    if base & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        if main == 4 and sub == 0:
            sub = 4  # AUTO without a sub-mode: AUTO.MISSION
        custom = (main << 16) | (sub << 24) if main == 4 else main << 16
        found = v.personality.mode_by_custom(custom)
        if found is None:
            return Refusal.TEMPORARILY_REJECTED if main == 4 else Refusal.ACCEPTED
        mode = found
    elif base & _M.MAV_MODE_FLAG_AUTO_ENABLED:
        mode = v.personality.mode_by_name("AUTO.MISSION")
    elif base & _M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
        name = ("POSCTL" if base & _M.MAV_MODE_FLAG_GUIDED_ENABLED else
                "STABILIZED" if base & _M.MAV_MODE_FLAG_STABILIZE_ENABLED else "MANUAL")
        mode = v.personality.mode_by_name(name)
    else:
        return Refusal.ACCEPTED
    return switch_mode(v, mode, now_s, extra)


def on_set_mode(v: Vehicle, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
    """SET_MODE (message 11). PX4 turns it into a DO_SET_MODE command, so its answer is a
    COMMAND_ACK for command 176 (mavlink_receiver.cpp handle_message_set_mode); ArduPilot
    answers with COMMAND_ACK(command = 11) (GCS_Common.cpp handle_set_mode)."""
    extra: list[MAVLinkMessage] = []
    base, custom = int(msg.base_mode), int(msg.custom_mode)
    if v.personality.name == "px4":
        command = _M.MAV_CMD_DO_SET_MODE
        result = px4_set_mode(v, base, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF,
                              now_s, extra)
    else:
        command = _M.MAVLINK_MSG_ID_SET_MODE
        result = cmd_set_mode(v, float(base), float(custom), 0.0, now_s, extra)
    v.counters.commands_executed += 1
    ack = command_ack(command, int(result), msg.get_srcSystem(), msg.get_srcComponent())
    return [ack, *extra]


def switch_mode(v: Vehicle, mode: FlightMode, now_s: float,
                extra: list[MAVLinkMessage]) -> Refusal:
    """A commanded mode change. Both autopilots accept any mode while disarmed and check it
    at arming (PX4 UserModeIntention::change "Always allow mode change while disarmed";
    ArduCopter Copter::set_mode ignore_checks = !motors->armed()); armed, the mode must
    be able to run (PX4 TEMPORARILY_REJECTED, ArduPilot FAILED)."""
    pers = v.personality
    refused = Refusal.TEMPORARILY_REJECTED if pers.name == "px4" else Refusal.FAILED
    if mode.behaviour is Behaviour.UNMODELLED:
        extra.append(statustext(f"{mode.name} is not modelled by the stub"))
        return refused
    if v.armed:
        if mode.needs_position and not v.ready(now_s):
            extra.append(statustext(f"{mode.name} refused: no position estimate",
                                    _M.MAV_SEVERITY_CRITICAL))
            return pers.not_ready_result
        if (pers.name == "px4" and mode.name == "OFFBOARD"
                and not v.offboard_available(now_s)):
            extra.append(statustext("Switching to Offboard is currently not available",
                                    _M.MAV_SEVERITY_CRITICAL))
            return Refusal.TEMPORARILY_REJECTED
    if mode is v.mode:
        return Refusal.ACCEPTED
    enter_mode(v, mode, now_s, "command")
    return Refusal.ACCEPTED


def enter_mode(v: Vehicle, mode: FlightMode, now_s: float, reason: str) -> None:
    """Switch to `mode` and set up what it flies (hold point, RTL, land, take-off)."""
    s = v.state
    previous = v.mode
    v.mode = mode
    v.hold_target = v.stopping_point()
    v.hold_braked = False
    v.hold_yaw_rad = s.yaw_rad
    if mode.behaviour is Behaviour.EXTERNAL:
        v.guided_stopped = False
        if v.personality.name == "ardupilot":
            v.setpoint = None  # GUIDED starts by holding where it is
    if mode.behaviour is not Behaviour.EXTERNAL:
        v.guided_takeoff_down_m = None
    if mode.behaviour is Behaviour.RTL:
        rtl_alt_m = v.p("RTL_RETURN_ALT", "RTL_ALT", 0.01)
        v.rtl_height_m = max(v.height_above_home_m(), rtl_alt_m)
        home_n, home_e, _ = v.home_ned
        near = math.hypot(s.north_m - home_n, s.east_m - home_e) < 1.0
        v.rtl_phase = "land" if near else "climb"
        v.land_point = (s.north_m, s.east_m) if near else (home_n, home_e)
    if mode.behaviour is Behaviour.LAND:
        v.land_point = (s.north_m, s.east_m)
    if mode.behaviour is Behaviour.TAKEOFF:
        v.takeoff_down_m = v.home_ned[2] - v.params["MIS_TAKEOFF_ALT"]
    _log.info("mode %s -> %s (%s)", previous.name, mode.name, reason)


def cmd_takeoff(v: Vehicle, alt_param: float, now_s: float,
                extra: list[MAVLinkMessage]) -> Refusal:
    """NAV_TAKEOFF: PX4 switches to AUTO.TAKEOFF (p7 above mean sea level); ArduCopter takes
    off in GUIDED, armed and landed, to p7 m above home."""
    pers = v.personality
    if pers.name == "px4":
        # Commander: NAV_TAKEOFF is a switch to AUTO.TAKEOFF, so it follows the mode rules
        # (accepted while disarmed; the climb starts once armed).
        if math.isfinite(alt_param):
            height_m = alt_param - v.home_point().alt_m  # PX4: param7 is AMSL
        else:
            height_m = v.params["MIS_TAKEOFF_ALT"]
        if not 0.5 <= height_m <= 500.0:
            return Refusal.DENIED
        assert pers.takeoff_mode is not None
        result = switch_mode(v, pers.mode_by_name(pers.takeoff_mode), now_s, extra)
        if result is Refusal.ACCEPTED:
            v.takeoff_down_m = v.home_ned[2] - height_m
        return result
    if not v.ready(now_s):
        return pers.not_ready_result
    if not v.armed:
        extra.append(statustext("Takeoff refused: disarmed", _M.MAV_SEVERITY_CRITICAL))
        return Refusal.FAILED
    # ArduPilot: GUIDED only, from the ground, param7 is the height above home
    if v.mode.name != "GUIDED":
        extra.append(statustext("Takeoff refused: mode not GUIDED",
                                _M.MAV_SEVERITY_CRITICAL))
        return Refusal.FAILED
    if not v.state.on_ground:
        return Refusal.FAILED
    if not (math.isfinite(alt_param) and 0.5 <= alt_param <= 500.0):
        return Refusal.FAILED
    v.guided_takeoff_down_m = v.home_ned[2] - alt_param  # above home
    v.setpoint = None
    return Refusal.ACCEPTED

