"""Failsafes and timeouts: PX4's offboard loss (COM_OF_LOSS_T, COM_OBL_RC_ACT), ArduPilot's
GUID_TIMEOUT, the low-battery failsafe, the fence, and the auto-disarm on the ground. Each runs
once per simulation step and returns the STATUSTEXTs it causes. Rules and sources in docs/stub.md.
"""

from __future__ import annotations

import logging

from sim_vehicle_stub.modes import enter_mode, set_armed
from sim_vehicle_stub.personality import Behaviour, Refusal
from sim_vehicle_stub.state import Vehicle, finite
from sim_vehicle_stub.telemetry import statustext
from swarmcore.frames import ned_to_enu
from swarmcore.mavlink import MAVLinkMessage, mavlink2

_log = logging.getLogger("sim_vehicle_stub.vehicle")
_M = mavlink2
LAND_DISARM_DELAY_ARDUPILOT_S = 1.0
# PX4 acts on a lost offboard signal this long after COM_OF_LOSS_T has run out (measured on PX4
# SITL with the default parameters: AUTO.RTL 1.1-1.5 s after the last setpoint, COM_OF_LOSS_T 1 s).
PX4_FAILSAFE_REACTION_S = 0.3
# COM_OBL_RC_ACT -> the mode PX4 ends in without RC (0-2 ask for POSCTL/ALTCTL/STABILIZED, which
# cannot run without RC: PX4 falls back to its RC-loss action, NAV_RCL_ACT = Return; measured).
PX4_OFFBOARD_LOSS_MODES: dict[int, str | None] = {
    0: "AUTO.RTL", 1: "AUTO.RTL", 2: "AUTO.RTL", 3: "AUTO.RTL", 4: "AUTO.LAND", 5: "AUTO.LOITER",
    6: None, 7: None,  # 6 terminate, 7 disarm: motors off
}


def mode_timeouts(v: Vehicle, now_s: float) -> list[MAVLinkMessage]:
    """PX4 offboard loss and ArduPilot GUID_TIMEOUT, armed in OFFBOARD/GUIDED."""
    if v.mode.behaviour is not Behaviour.EXTERNAL or not v.armed:
        return []
    sp = v.setpoint
    if v.personality.name == "px4":
        return px4_offboard_loss(v, now_s)
    if (sp is not None and sp.is_velocity and not v.guided_stopped
            and now_s - sp.time_s > v.params["GUID_TIMEOUT"]):
        v.guided_stopped = True
        v.hold_target = v.stopping_point()
        v.hold_braked = False
        v.hold_yaw_rad = v.state.yaw_rad
        v.setpoint = None
        _log.info("GUIDED velocity target timed out: stopping")
    return []


def px4_offboard_loss(v: Vehicle, now_s: float) -> list[MAVLinkMessage]:
    """PX4's offboard-loss failsafe (failsafe.cpp fromOffboardLossActParam): once the signal
    is older than COM_OF_LOSS_T, the COM_OBL_RC_ACT action, PX4_FAILSAFE_REACTION_S later."""
    last = v.last_setpoint_s if v.last_setpoint_s is not None else v.armed_s
    if now_s < last + v.params["COM_OF_LOSS_T"] + PX4_FAILSAFE_REACTION_S:
        return []
    v.setpoint = None
    action = int(v.params["COM_OBL_RC_ACT"])
    target = PX4_OFFBOARD_LOSS_MODES.get(action, "AUTO.RTL")
    if target is None:
        set_armed(v, False, now_s)
        text = "Failsafe activated: no offboard signal, motors off"
    else:
        enter_mode(v, v.personality.mode_by_name(target), now_s,
                   "offboard signal lost")
        text = f"Failsafe activated: no offboard signal, {target}"
    return [statustext(text, _M.MAV_SEVERITY_CRITICAL)]


def battery_failsafe(v: Vehicle, now_s: float) -> list[MAVLinkMessage]:
    """Once per arming, in flight: PX4 BAT_CRIT_THR -> RTL (COM_LOW_BAT_ACT != 0),
    ArduPilot BATT_LOW_MAH -> BATT_FS_LOW_ACT."""
    if v.low_battery_latched or not v.armed or v.state.on_ground:
        return []
    if v.personality.name == "px4":
        if v.params["COM_LOW_BAT_ACT"] == 0:
            return []
        low = v.battery_remaining() <= v.params["BAT_CRIT_THR"]
        action = "rtl"
    else:
        low = ardupilot_low_capacity(v) or ardupilot_low_voltage(v, now_s)
        act = int(v.params["BATT_FS_LOW_ACT"])
        action = {1: "land", 2: "rtl"}.get(act, "none")
    if not low:
        return []
    v.low_battery_latched = True
    out = [statustext("Battery low: failsafe", _M.MAV_SEVERITY_CRITICAL)]
    if action == "rtl" and v.mode.behaviour not in (Behaviour.RTL, Behaviour.LAND):
        enter_mode(v, v.personality.mode_by_name(v.personality.rtl_mode), now_s,
                   "low battery")
    elif action == "land" and v.mode.behaviour is not Behaviour.LAND:
        enter_mode(v, v.personality.mode_by_name(v.personality.land_mode), now_s,
                   "low battery")
    return out


def ardupilot_low_capacity(v: Vehicle) -> bool:
    """AP_BattMonitor_Backend::check_failsafe_types: remaining mAh at or below BATT_LOW_MAH."""
    remaining_mah = v.battery_capacity_mah() - v.consumed_mah
    return v.params["BATT_LOW_MAH"] > 0 and remaining_mah <= v.params["BATT_LOW_MAH"]


def ardupilot_low_voltage(v: Vehicle, now_s: float) -> bool:
    """AP_BattMonitor_Backend::update_failsafes: the voltage below BATT_LOW_VOLT for
    BATT_LOW_TIMER seconds (the raw voltage, BATT_FS_VOLTSRC 0)."""
    threshold_v = v.params["BATT_LOW_VOLT"]
    if threshold_v <= 0 or v.battery_voltage_v() >= threshold_v:
        v.low_voltage_since_s = None
        return False
    if v.low_voltage_since_s is None:
        v.low_voltage_since_s = now_s
    return now_s - v.low_voltage_since_s >= v.params["BATT_LOW_TIMER"]


def battery_reset(v: Vehicle, mask: float, percentage: float) -> Refusal:
    """ArduPilot MAV_CMD_BATTERY_RESET (GCS_MAVLINK::handle_command_battery_reset ->
    AP_BattMonitor::reset_remaining_mask -> AP_BattMonitor_Backend::reset_remaining): the
    monitors in the mask get consumed mAh = (100 - percentage) % of BATT_CAPACITY, the
    percentage clipped to 0..100, and their failsafe state is re-evaluated. Armed or not: no
    check refuses it. The stub has one monitor (bit 0); a mask without it changes nothing and
    is ACCEPTED, as the loop over the existing instances does. In the stub the pack is the
    monitor: the reset is the swap itself (a fresh pack, then the command)."""
    if not finite(mask, percentage):
        return Refusal.FAILED
    if int(mask) & 1:
        v.battery.capacity_mah = v.battery_capacity_mah()
        v.battery.reset(percentage)
        v.low_voltage_since_s = None
        if not ardupilot_low_capacity(v):
            v.low_battery_latched = False
        _log.info("battery reset to %.0f %%", min(100.0, max(0.0, percentage)))
    return Refusal.ACCEPTED


def fence_check(v: Vehicle, now_s: float) -> list[MAVLinkMessage]:
    """An enforced fence left: the fence action once per excursion."""
    if not v.fence_enabled() or not v.armed or v.state.on_ground:
        v.fence_breached = False
        return []
    s = v.state
    east, north, _ = ned_to_enu(s.north_m, s.east_m, s.down_m)
    inside = v.missions.fence.contains(east, north)
    if inside:
        v.fence_breached = False
        return []
    if v.fence_breached:
        return []
    v.fence_breached = True
    pers = v.personality
    if pers.name == "px4":
        action = {2: "hold", 3: "rtl", 5: "land"}.get(int(v.params["GF_ACTION"]), "warn")
    else:
        action = {1: "rtl", 2: "land"}.get(int(v.params["FENCE_ACTION"]), "warn")
    target = {"hold": pers.hold_mode, "rtl": pers.rtl_mode, "land": pers.land_mode}.get(action)
    if target is not None and v.mode.name != target:
        enter_mode(v, pers.mode_by_name(target), now_s, "fence breach")
    return [statustext(f"Geofence breached: {action}", _M.MAV_SEVERITY_CRITICAL)]


def auto_disarm(v: Vehicle, now_s: float) -> list[MAVLinkMessage]:
    """Disarm on the ground after COM_DISARM_PRFLT/COM_DISARM_LAND (PX4) or DISARM_DELAY
    (ArduPilot; 1 s after a LAND/RTL touchdown)."""
    if not v.armed:
        return []
    s = v.state
    if not s.landed:
        v.landed_since_s = None
        return []
    if v.landed_since_s is None:
        v.landed_since_s = now_s
    on_ground_s = now_s - v.landed_since_s
    if v.personality.name == "px4":
        delay = v.params["COM_DISARM_LAND" if v.flown_since_arm else "COM_DISARM_PRFLT"]
    elif v.mode.behaviour in (Behaviour.LAND, Behaviour.RTL) and v.flown_since_arm:
        delay = LAND_DISARM_DELAY_ARDUPILOT_S
    else:
        delay = v.params["DISARM_DELAY"]
    if delay <= 0 or on_ground_s < delay:
        return []
    if v.mode.behaviour is Behaviour.EXTERNAL and v.guided_takeoff_down_m is not None:
        return []
    set_armed(v, False, now_s)
    return [statustext("Disarmed on the ground")]

