"""What the stub vehicle sends: the telemetry streams (default rates, SET_MESSAGE_INTERVAL,
REQUEST_MESSAGE, ArduPilot's REQUEST_DATA_STREAM) and one builder per message.

Builders are functions of the vehicle's state and the simulated time; `Streams` decides when each
stream falls due. Rates and message contents are documented in docs/stub.md ("Telemetry").
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from sim_vehicle_stub.personality import ARDUPILOT_STREAM_GROUPS, Behaviour, Refusal
from sim_vehicle_stub.state import Vehicle
from swarmcore.mavlink import MAVLinkMessage, mavlink2

_M = mavlink2
MAX_CATCH_UP = 10  # stream messages sent at once for one stream after the loop fell behind
_UNIX_EPOCH_AT_BOOT_S = time.time()  # SYSTEM_TIME: this plus the simulated time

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
NEEDS_ESTIMATE = frozenset({
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    _M.MAVLINK_MSG_ID_HOME_POSITION,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
})


def statustext(text: str, severity: int = _M.MAV_SEVERITY_INFO) -> MAVLinkMessage:
    return _M.MAVLink_statustext_message(severity, text[:50].encode("ascii", "replace"))


def command_ack(command: int, result: int, sysid: int, compid: int) -> MAVLinkMessage:
    return _M.MAVLink_command_ack_message(command, result, 0, 0, sysid, compid)


class Streams:
    """The periodic streams of one vehicle: message id -> interval, and when each falls due."""

    def __init__(self, vehicle: Vehicle, now_s: float) -> None:
        self.vehicle = vehicle
        self.intervals_s: dict[int, float] = {
            msg_id: 1.0 / hz for msg_id, hz in vehicle.personality.default_rates_hz.items()
        }
        self.next_due: dict[int, float] = dict.fromkeys(self.intervals_s, now_s)

    def interval_s(self, msg_id: int) -> float | None:
        """The current interval of a stream, None when it is off."""
        return self.intervals_s.get(msg_id)

    def due(self, now_s: float) -> list[MAVLinkMessage]:
        """Every stream message due at now_s (a few per stream at most, to catch up a stall)."""
        v = self.vehicle
        out: list[MAVLinkMessage] = []
        ready = v.ready(now_s)
        for msg_id, interval_s in list(self.intervals_s.items()):
            due = self.next_due.get(msg_id, now_s)
            if due > now_s:
                continue
            count = 0
            while due <= now_s and count < MAX_CATCH_UP:
                due += interval_s
                count += 1
            if due <= now_s:  # too far behind: skip the rest, and count them
                v.counters.telemetry_skipped += int((now_s - due) // interval_s) + 1
                due = now_s + interval_s
            self.next_due[msg_id] = due
            if msg_id in NEEDS_ESTIMATE and not ready:
                continue
            if msg_id == _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN and v.personality.name == "px4":
                continue  # PX4's stream sends only when the origin changes (see announce)
            if (msg_id == _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT
                    and v.personality.name != "ardupilot"):
                continue
            message = build(v, msg_id, now_s)
            out.extend([message] * count)
            v.counters.telemetry_sent += count
        return out

    def next_due_s(self) -> float:
        """When the next stream message falls due."""
        return min(self.next_due.values(), default=self.vehicle.last_step_s + 1.0)

    def set_interval(self, msg_id_f: float, interval_us: float, now_s: float) -> Refusal:
        """MAV_CMD_SET_MESSAGE_INTERVAL: µs; -1 off, 0 the default."""
        if not (math.isfinite(msg_id_f) and math.isfinite(interval_us)):
            return Refusal.DENIED
        msg_id = int(msg_id_f)
        if msg_id not in STREAMABLE:
            return Refusal.UNSUPPORTED
        if interval_us < -1:
            return Refusal.DENIED
        if interval_us == -1:
            self.intervals_s.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
        elif interval_us == 0:
            default_hz = self.vehicle.personality.default_rates_hz.get(msg_id)
            if default_hz is None:
                self.intervals_s.pop(msg_id, None)
            else:
                self.intervals_s[msg_id] = 1.0 / default_hz
                self.next_due[msg_id] = now_s
        else:
            self.intervals_s[msg_id] = max(interval_us * 1e-6, 0.001)
            self.next_due[msg_id] = now_s
        return Refusal.ACCEPTED

    def request(self, msg_id_f: float, now_s: float, extra: list[MAVLinkMessage]) -> Refusal:
        """MAV_CMD_REQUEST_MESSAGE: the message goes into `extra` (sent after the ACK)."""
        if not math.isfinite(msg_id_f):
            return Refusal.DENIED
        msg_id = int(msg_id_f)
        if msg_id not in REQUESTABLE:
            return Refusal.UNSUPPORTED
        if msg_id in NEEDS_ESTIMATE and not self.vehicle.ready(now_s):
            return Refusal.TEMPORARILY_REJECTED
        extra.append(build(self.vehicle, msg_id, now_s))
        return Refusal.ACCEPTED

    def request_data_stream(self, msg: MAVLinkMessage, now_s: float) -> list[MAVLinkMessage]:
        """ArduPilot's REQUEST_DATA_STREAM (groups of messages at one rate)."""
        if self.vehicle.personality.name != "ardupilot":
            return []
        stream_id = int(msg.req_stream_id)
        groups = (
            list(ARDUPILOT_STREAM_GROUPS) if stream_id == _M.MAV_DATA_STREAM_ALL else [stream_id]
        )
        rate_hz = float(msg.req_message_rate)
        for group in groups:
            for msg_id in ARDUPILOT_STREAM_GROUPS.get(group, ()):
                if msg.start_stop and rate_hz > 0:
                    self.intervals_s[msg_id] = 1.0 / rate_hz
                    self.next_due[msg_id] = now_s
                else:
                    self.intervals_s.pop(msg_id, None)
        return []

    def announce_origin_and_home(self, now_s: float) -> list[MAVLinkMessage]:
        """The unasked sends when the origin or home is set. ArduPilot (AP_AHRS::set_home) sends
        HOME_POSITION and GPS_GLOBAL_ORIGIN to every link whenever home is set; PX4 sends
        GPS_GLOBAL_ORIGIN only when its EKF origin changes (streams/GPS_GLOBAL_ORIGIN.hpp)."""
        v = self.vehicle
        if v.personality.name == "ardupilot":
            return [home_position(v, now_s), gps_global_origin(v, now_s)]
        if _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN in self.intervals_s:
            return [gps_global_origin(v, now_s)]
        return []


def build(v: Vehicle, msg_id: int, now_s: float) -> MAVLinkMessage:
    """The message `msg_id` (one of REQUESTABLE) as it is now."""
    return BUILDERS[msg_id](v, now_s)


def base_mode(v: Vehicle) -> int:
    flags = _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode.behaviour is not Behaviour.HOLD or v.mode.needs_position:
        flags |= _M.MAV_MODE_FLAG_GUIDED_ENABLED
    if v.armed:
        flags |= _M.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def heartbeat(v: Vehicle, now_s: float) -> MAVLinkMessage:
    status = _M.MAV_STATE_ACTIVE if v.armed else _M.MAV_STATE_STANDBY
    if v.low_battery_latched:
        status = _M.MAV_STATE_CRITICAL
    return _M.MAVLink_heartbeat_message(
        _M.MAV_TYPE_QUADROTOR, v.personality.mav_autopilot, base_mode(v),
        v.mode.custom_mode, status, 3,
    )


def sys_status(v: Vehicle, now_s: float) -> MAVLinkMessage:
    sensors = (
        _M.MAV_SYS_STATUS_SENSOR_3D_GYRO | _M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | _M.MAV_SYS_STATUS_SENSOR_3D_MAG | _M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | _M.MAV_SYS_STATUS_SENSOR_GPS | _M.MAV_SYS_STATUS_AHRS
        | _M.MAV_SYS_STATUS_SENSOR_BATTERY | _M.MAV_SYS_STATUS_PREARM_CHECK
    )
    health = sensors
    if not v.ready(now_s):
        health &= ~(_M.MAV_SYS_STATUS_SENSOR_GPS | _M.MAV_SYS_STATUS_AHRS)
    if not v.prearm_ok(now_s):
        health &= ~_M.MAV_SYS_STATUS_PREARM_CHECK
    if v.low_battery_latched:
        health &= ~_M.MAV_SYS_STATUS_SENSOR_BATTERY
    return _M.MAVLink_sys_status_message(
        sensors, sensors, health, 200, int(v.battery_voltage_v() * 1000),
        int(v.battery_current_a() * 100), remaining_pct(v, "SYS_STATUS"),
        0, 0, 0, 0, 0, 0,
    )


def extended_sys_state(v: Vehicle, now_s: float) -> MAVLinkMessage:
    s = v.state
    if s.landed:
        landed = _M.MAV_LANDED_STATE_ON_GROUND
    elif v.mode.behaviour is Behaviour.LAND or (
            v.mode.behaviour is Behaviour.RTL and v.rtl_phase == "land"):
        landed = _M.MAV_LANDED_STATE_LANDING
    elif v.mode.behaviour is Behaviour.TAKEOFF or v.guided_takeoff_down_m is not None:
        landed = _M.MAV_LANDED_STATE_TAKEOFF
    else:
        landed = _M.MAV_LANDED_STATE_IN_AIR
    return _M.MAVLink_extended_sys_state_message(_M.MAV_VTOL_STATE_MC, landed)


def global_position_int(v: Vehicle, now_s: float) -> MAVLinkMessage:
    s = v.state
    n, e, d = v.reported_position_ned_m()
    point = v.geodetic(n, e, d)
    hdg = round(math.degrees(s.yaw_rad) * 100) % 36000
    return _M.MAVLink_global_position_int_message(
        v.time_boot_ms(now_s), round(point.lat_deg * 1e7),
        round(point.lon_deg * 1e7), round(point.alt_m * 1000),
        round((v.home_ned[2] - d) * 1000),
        round(s.vn_m_s * 100), round(s.ve_m_s * 100), round(s.vd_m_s * 100),
        hdg,
    )


def local_position_ned(v: Vehicle, now_s: float) -> MAVLinkMessage:
    s = v.state
    n, e, d = v.reported_position_ned_m()
    return _M.MAVLink_local_position_ned_message(
        v.time_boot_ms(now_s), n, e, d, s.vn_m_s, s.ve_m_s, s.vd_m_s
    )


def attitude(v: Vehicle, now_s: float) -> MAVLinkMessage:
    s = v.state
    return _M.MAVLink_attitude_message(
        v.time_boot_ms(now_s), 0.0, 0.0, s.yaw_rad, 0.0, 0.0, s.yaw_rate_rad_s
    )


def home_position(v: Vehicle, now_s: float) -> MAVLinkMessage:
    """Home: latitude, longitude, altitude above mean sea level (mm), and x, y, z its
    position in the local frame about the EKF origin."""
    h = v.home_point()
    n, e, d = v.home_ned
    return _M.MAVLink_home_position_message(
        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000),
        n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int((v.home_set_s - v.boot_s) * 1e6),
    )


def gps_global_origin(v: Vehicle, now_s: float) -> MAVLinkMessage:
    """The EKF origin (altitude above mean sea level, mm)."""
    h = v.origin
    set_s = v.boot_s + v.ready_after_s  # when the EKF set it (PX4 ref_timestamp)
    return _M.MAVLink_gps_global_origin_message(
        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000),
        int((set_s - v.boot_s) * 1e6),
    )


def remaining_pct(v: Vehicle, message: str) -> int:
    """battery_remaining as each autopilot rounds it: ArduPilot truncates (AP_BattMonitor_Backend
    ::capacity_remaining_pct stores 100 x remaining mAh / capacity into a uint8), PX4 rounds up in
    SYS_STATUS (streams/SYS_STATUS.hpp: ceilf) and to the nearest in BATTERY_STATUS
    (streams/BATTERY_STATUS.hpp: roundf)."""
    pct = 100.0 * v.battery_remaining()
    if v.personality.name != "px4":
        return int(pct)
    return math.ceil(pct) if message == "SYS_STATUS" else round(pct)


def battery_status(v: Vehicle, now_s: float) -> MAVLinkMessage:
    cell_mv = int(v.battery_voltage_v() / 4.0 * 1000)
    voltages = [cell_mv] * 4 + [65535] * 6
    return _M.MAVLink_battery_status_message(
        0, _M.MAV_BATTERY_FUNCTION_ALL, _M.MAV_BATTERY_TYPE_LIPO, 2500, voltages,
        int(v.battery_current_a() * 100), int(v.consumed_mah), -1,
        remaining_pct(v, "BATTERY_STATUS"),
    )


def system_time(v: Vehicle, now_s: float) -> MAVLinkMessage:
    unix_us = int((_UNIX_EPOCH_AT_BOOT_S + (now_s - v.boot_s)) * 1e6)
    return _M.MAVLink_system_time_message(unix_us, v.time_boot_ms(now_s))


def gps_raw_int(v: Vehicle, now_s: float) -> MAVLinkMessage:
    ready = v.ready(now_s)
    n, e, d = v.reported_position_ned_m()
    point = v.geodetic(n, e, d)
    s = v.state
    cog = round(math.degrees(math.atan2(s.ve_m_s, s.vn_m_s)) * 100) % 36000
    return _M.MAVLink_gps_raw_int_message(
        int((now_s - v.boot_s) * 1e6),
        _M.GPS_FIX_TYPE_3D_FIX if ready else _M.GPS_FIX_TYPE_NO_FIX,
        round(point.lat_deg * 1e7) if ready else 0,
        round(point.lon_deg * 1e7) if ready else 0,
        round(point.alt_m * 1000) if ready else 0,
        80 if ready else 9999, 120 if ready else 9999,
        round(math.hypot(s.vn_m_s, s.ve_m_s) * 100), cog, 12 if ready else 0,
    )


def ekf_status_report(v: Vehicle, now_s: float) -> MAVLinkMessage:
    flags = _M.EKF_ATTITUDE
    if v.ready(now_s):
        flags |= (_M.EKF_VELOCITY_HORIZ | _M.EKF_VELOCITY_VERT | _M.EKF_POS_HORIZ_REL
                  | _M.EKF_POS_HORIZ_ABS | _M.EKF_POS_VERT_ABS | _M.EKF_PRED_POS_HORIZ_REL
                  | _M.EKF_PRED_POS_HORIZ_ABS)
    else:
        flags |= _M.EKF_UNINITIALIZED
    return _M.MAVLink_ekf_status_report_message(flags, 0.05, 0.05, 0.05, 0.05, 0.0)


def autopilot_version(v: Vehicle, now_s: float) -> MAVLinkMessage:
    caps = (
        _M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | _M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | _M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | (_M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if v.personality.param_bytewise
           else _M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    )
    return _M.MAVLink_autopilot_version_message(
        caps, v.personality.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
        0x5354_5542_0000_0000 | v.sysid,
    )


BUILDERS: dict[int, Callable[[Vehicle, float], MAVLinkMessage]] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    _M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    _M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    _M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    _M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    _M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status_report,
    _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
