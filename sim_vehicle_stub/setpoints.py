"""Setpoints and what each mode flies: SET_POSITION_TARGET_LOCAL_NED validation and acceptance,
the motion command of every mode (hold, OFFBOARD/GUIDED targets, take-off, land, RTL), and the
transitions the motion itself completes (take-off reached, RTL phases). Rules and sources in
docs/stub.md ("Setpoints").
"""

from __future__ import annotations

import logging
import math
import time

from sim_vehicle_stub.kinematics import HOVER, MotionCommand
from sim_vehicle_stub.modes import enter_mode
from sim_vehicle_stub.personality import Behaviour
from sim_vehicle_stub.state import Setpoint, Vehicle, finite
from swarmcore.frames import wrap_pi
from swarmcore.mavlink import MAVLinkMessage, mavlink2

_log = logging.getLogger("sim_vehicle_stub.vehicle")
_M = mavlink2
MAX_SETPOINT_SPEED_M_S = 50.0
MAX_SETPOINT_DISTANCE_M = 100_000.0
MAX_SETPOINT_YAW_RATE_RAD_S = 20.0
MAX_SETPOINT_YAW_RAD = 4.0 * math.pi
TARGET_REACHED_M = 0.3

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
_POS_BITS = 0b111
_VEL_BITS = 0b111000
_ACC_BITS = 0b111000000
_FORCE_BIT = 512
_YAW_BIT = 1024
_YAW_RATE_BIT = 2048


def on_position_target(v: Vehicle, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
    """SET_POSITION_TARGET_LOCAL_NED: refused (counted), ignored (not in OFFBOARD/GUIDED,
    disarmed, landed on ArduPilot) or taken as the target; never answered."""
    parsed = parse_setpoint(v, msg)
    if isinstance(parsed, str):
        v.counters.setpoints_refused += 1
        v.badlog.warning("setpoint", time.monotonic(), "refused setpoint: %s", parsed)
        return []
    v.last_setpoint_s = now_s  # PX4: offboard_control_mode is published in any mode
    if v.mode.behaviour is not Behaviour.EXTERNAL or not v.armed:
        v.counters.setpoints_ignored += 1
        return []
    if v.personality.name == "ardupilot":
        # mode_guided.cpp: a new target switches the guided sub-mode (set_velaccel,
        # set_destination), which ends a take-off; landed, the sub-modes only keep the
        # vehicle on the ground (is_disarmed_or_landed -> make_safe_ground_handling)
        v.guided_takeoff_down_m = None
        if v.state.on_ground:
            v.counters.setpoints_ignored += 1
            return []
    command, is_velocity = parsed
    v.setpoint = Setpoint(command, is_velocity, now_s)
    v.guided_stopped = False
    v.counters.setpoints_accepted += 1
    return []


def parse_setpoint(v: Vehicle, msg: MAVLinkMessage) -> tuple[MotionCommand, bool] | str:
    """The motion command a setpoint asks for and whether it is a velocity target, or why
    it is refused (frames, masks and limits in docs/stub.md)."""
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
    s = v.state
    cos_y, sin_y = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
    body = frame == _M.MAV_FRAME_BODY_NED
    if use_pos:
        x, y, z = float(msg.x), float(msg.y), float(msg.z)
        if not finite(x, y, z) or max(abs(x), abs(y), abs(z)) > MAX_SETPOINT_DISTANCE_M:
            return f"position ({x}, {y}, {z}) non-finite or out of range"
        if body:  # BODY_NED position: an offset from here, rotated by the heading
            x, y, z = (s.north_m + x * cos_y - y * sin_y, s.east_m + x * sin_y + y * cos_y,
                       s.down_m + z)
        if body and yaw is not None:
            yaw = wrap_pi(s.yaw_rad + yaw)
        return MotionCommand(position_ned_m=(x, y, z), yaw_rad=yaw,
                             yaw_rate_rad_s=yaw_rate, offboard=True), False
    vx, vy, vz = float(msg.vx), float(msg.vy), float(msg.vz)
    if not finite(vx, vy, vz) or math.sqrt(vx * vx + vy * vy + vz * vz) > (
            MAX_SETPOINT_SPEED_M_S):
        return f"velocity ({vx}, {vy}, {vz}) non-finite or out of range"
    if body:
        vx, vy = vx * cos_y - vy * sin_y, vx * sin_y + vy * cos_y
    return MotionCommand(velocity_ned_m_s=(vx, vy, vz), yaw_rad=yaw,
                         yaw_rate_rad_s=yaw_rate, offboard=True), True


HOLD_BRAKE_SPEED_M_S = 0.3


def motion_command(v: Vehicle, now_s: float) -> MotionCommand:
    """What the current mode flies now."""
    if not v.armed:
        return HOVER
    s = v.state
    behaviour = v.mode.behaviour
    if behaviour is Behaviour.HOLD:
        if s.on_ground:
            return HOVER  # armed on the ground without a takeoff: stays there
        return hold_command(v)
    if behaviour is Behaviour.EXTERNAL:
        if v.guided_takeoff_down_m is not None:
            n, e, _ = v.hold_target
            return MotionCommand(position_ned_m=(n, e, v.guided_takeoff_down_m),
                                 yaw_rad=v.hold_yaw_rad)
        if v.setpoint is not None:
            return v.setpoint.command
        return HOVER if s.on_ground else hold_command(v)
    if behaviour is Behaviour.TAKEOFF:
        n, e, _ = v.hold_target
        down = (v.takeoff_down_m if v.takeoff_down_m is not None
                else -v.params["MIS_TAKEOFF_ALT"])
        return MotionCommand(position_ned_m=(n, e, down), yaw_rad=v.hold_yaw_rad)
    if behaviour is Behaviour.LAND:
        return land_command(v, *v.land_point)
    if behaviour is Behaviour.RTL:
        if v.rtl_phase == "climb":
            return MotionCommand(position_ned_m=(s.north_m, s.east_m, v.rtl_down_m()),
                                 yaw_rad=v.hold_yaw_rad)
        if v.rtl_phase == "return":
            cruise = v.p("MPC_XY_CRUISE", "WPNAV_SPEED", 0.01)
            home_n, home_e, _ = v.home_ned
            return MotionCommand(position_ned_m=(home_n, home_e, v.rtl_down_m()),
                                 speed_xy_m_s=cruise, yaw_rad=v.hold_yaw_rad)
        return land_command(v, *v.land_point)
    return HOVER


def land_command(v: Vehicle, north_m: float, east_m: float) -> MotionCommand:
    """Descend over (north_m, east_m), slowly below the land-slow height."""
    s = v.state
    slow_below_m = v.p("MPC_LAND_ALT1", "LAND_ALT_LOW", 0.01)
    slow_m_s = v.p("MPC_LAND_SPEED", "LAND_SPEED", 0.01)
    speed = slow_m_s if s.height_m <= slow_below_m else v.kin.limits.max_speed_down_m_s
    gain = v.kin.limits.position_gain_1_s
    vn, ve = gain * (north_m - s.north_m), gain * (east_m - s.east_m)
    return MotionCommand(velocity_ned_m_s=(vn, ve, speed), yaw_rad=v.hold_yaw_rad)


def hold_command(v: Vehicle) -> MotionCommand:
    """Hold the hold point and heading. With the autopilots' response model a moving vehicle
    first brakes (a zero velocity target, as GUIDED's timeout and the holds do) to the hold point,
    its stopping point; then the point is held."""
    s = v.state
    if not v.hold_braked:
        moving = math.sqrt(s.vn_m_s**2 + s.ve_m_s**2 + s.vd_m_s**2) > HOLD_BRAKE_SPEED_M_S
        if v.kin.response is not None and moving:
            return MotionCommand(velocity_ned_m_s=(0.0, 0.0, 0.0), yaw_rad=v.hold_yaw_rad)
        v.hold_braked = True
    return MotionCommand(position_ned_m=v.hold_target, yaw_rad=v.hold_yaw_rad)


def after_motion(v: Vehicle, now_s: float) -> list[MAVLinkMessage]:
    """Transitions the motion completes: take-off reached (PX4 -> hold, ArduPilot GUIDED
    keeps the height), the RTL phases."""
    s = v.state
    if not s.on_ground:
        v.flown_since_arm = v.flown_since_arm or v.armed
    behaviour = v.mode.behaviour
    if (behaviour is Behaviour.TAKEOFF and v.takeoff_down_m is not None
            and abs(s.down_m - v.takeoff_down_m) < TARGET_REACHED_M):
        enter_mode(v, v.personality.mode_by_name(v.personality.hold_mode),
                   now_s, "takeoff complete")
        # PX4's navigator loiters at the take-off setpoint (not where it was when it got close)
        v.hold_target = (v.hold_target[0], v.hold_target[1], v.takeoff_down_m)
        v.hold_braked = True
        v.takeoff_down_m = None
    if behaviour is Behaviour.EXTERNAL and v.guided_takeoff_down_m is not None and abs(
            s.down_m - v.guided_takeoff_down_m) < TARGET_REACHED_M:
        # the take-off target is held (ModeGuided::takeoff_run: complete once at the height)
        v.hold_target = (s.north_m, s.east_m, v.guided_takeoff_down_m)
        v.hold_braked = True
        v.guided_takeoff_down_m = None
        _log.info("GUIDED takeoff complete")
    if behaviour is Behaviour.RTL:
        home_n, home_e, _ = v.home_ned
        if v.rtl_phase == "climb" and (
                v.height_above_home_m() >= v.rtl_height_m - TARGET_REACHED_M):
            v.rtl_phase = "return"
        elif v.rtl_phase == "return" and math.hypot(s.north_m - home_n,
                                                     s.east_m - home_e) < 0.5:
            v.rtl_phase = "land"
            v.land_point = (home_n, home_e)
    return []

