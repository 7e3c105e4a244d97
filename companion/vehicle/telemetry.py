"""Telemetry -> the drone's state in the MISSION frame, and the vehicle's readiness to fly.

Position comes from GLOBAL_POSITION_INT through `swarmcore.geodesy.LocalTangentPlane` at the
plan's origin, never from LOCAL_POSITION_NED: each vehicle's local NED frame is relative to its
own EKF origin, so two drones' local positions are not comparable (DESIGN.md). Velocity is
GLOBAL_POSITION_INT vx/vy/vz (NED, cm/s) turned to ENU by `swarmcore.frames`; yaw and yaw rate
from ATTITUDE (NED) likewise.

Each `on_*` method takes one message; a message with out-of-range or non-finite fields is dropped
and counted (`dropped`), so a malformed frame never becomes a state, let alone a setpoint.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass

from companion.vehicle.autopilot import (
    MAV_MODE_FLAG_SAFETY_ARMED,
    Autopilot,
    FlightMode,
    decode_mode,
    detect_autopilot,
)
from swarmcore.frames import ned_to_enu, yaw_ned_to_enu, yaw_rate_ned_to_enu
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.logsetup import RateLimitedLog
from swarmcore.mavlink.codec import MAVLinkMessage

logger = logging.getLogger(__name__)

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR) that must be healthy to fly, with their names.
SENSORS_REQUIRED: dict[int, str] = {
    1: "gyro",
    2: "accelerometer",
    4: "magnetometer",
    8: "barometer",
    32: "GPS",
    2097152: "AHRS",
}
MAV_SYS_STATUS_PREARM_CHECK = 268435456

EKF_ATTITUDE = 1
EKF_VELOCITY_HORIZ = 2
EKF_POS_HORIZ_ABS = 16
EKF_POS_VERT_ABS = 32
EKF_CONST_POS_MODE = 128
EKF_UNINITIALIZED = 1024
EKF_REQUIRED = EKF_ATTITUDE | EKF_VELOCITY_HORIZ | EKF_POS_HORIZ_ABS | EKF_POS_VERT_ABS

GPS_FIX_TYPE_3D = 3


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class VehicleState:
    """One vehicle's state, mission ENU frame. Times are vehicle seconds (`VehicleClock`).

    `position_valid` is False until a usable GLOBAL_POSITION_INT has arrived (then x/y/z are 0).
    """

    time_s: float
    autopilot: Autopilot | None
    mode: FlightMode
    custom_mode: int
    armed: bool
    landed_state: LandedState
    position_valid: bool
    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rad: float
    omega_rad_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    position_time_s: float
    battery_remaining_frac: float | None
    battery_voltage_v: float | None
    home: GeoPoint | None = None  # HOME_POSITION: altitude above mean sea level
    battery_current_a: float | None = None  # SYS_STATUS / BATTERY_STATUS current_battery
    battery_consumed_mah: float | None = None  # BATTERY_STATUS current_consumed
    battery_time_s: float = -math.inf  # when the last battery reading arrived

    @property
    def in_air(self) -> bool:
        if self.landed_state is LandedState.UNDEFINED:
            return self.armed and self.relative_alt_m > 0.5
        return self.landed_state in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)


@dataclass(frozen=True, slots=True)
class Readiness:
    """Whether the vehicle can be armed and flown, and if not, every reason why not."""

    ready: bool
    reasons: tuple[str, ...]

    def __str__(self) -> str:
        return "ready" if self.ready else "not ready: " + "; ".join(self.reasons)


def _finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


class TelemetryTracker:
    """Latest telemetry of one vehicle, kept per message type; `state()` makes a snapshot."""

    def __init__(self, plane: LocalTangentPlane) -> None:
        self.plane = plane
        self.autopilot: Autopilot | None = None
        self.base_mode = 0
        self.custom_mode = 0
        self.system_status = 0
        self.heartbeats = 0
        self.landed_state = LandedState.UNDEFINED
        self.geo: GeoPoint | None = None
        self.relative_alt_m = 0.0
        self.enu_m = (0.0, 0.0, 0.0)
        self.vel_enu_m_s = (0.0, 0.0, 0.0)
        self.position_time_s = -math.inf
        self.position_wall_s = -math.inf
        self.yaw_rad = 0.0
        self.omega_rad_s = 0.0
        self.sensors_present = 0
        self.sensors_enabled = 0
        self.sensors_health = 0
        self.sys_status_seen = False
        self.battery_remaining_frac: float | None = None
        self.battery_voltage_v: float | None = None
        self.battery_current_a: float | None = None
        self.battery_consumed_mah: float | None = None
        self.battery_time_s = -math.inf
        self.gps_fix_type: int | None = None
        self.ekf_flags: int | None = None
        self.home: GeoPoint | None = None
        self.gps_origin: GeoPoint | None = None
        self.dropped = 0
        self._bad_log = RateLimitedLog(logger)

    def _drop(self, msg: MAVLinkMessage, why: str, now_s: float) -> None:
        self.dropped += 1
        self._bad_log.warning(msg.get_type(), now_s, "dropped %s: %s", msg.get_type(), why)

    # -- handlers (one per message type) ------------------------------------------------------
    def on_heartbeat(self, msg: MAVLinkMessage, now_s: float) -> None:
        autopilot = detect_autopilot(int(msg.autopilot))
        if autopilot is None:
            return
        if self.autopilot is not None and autopilot is not self.autopilot:
            logger.warning("autopilot changed from %s to %s", self.autopilot.value,
                           autopilot.value)
        self.autopilot = autopilot
        self.base_mode = int(msg.base_mode)
        self.custom_mode = int(msg.custom_mode)
        self.system_status = int(msg.system_status)
        self.heartbeats += 1

    def on_global_position_int(self, msg: MAVLinkMessage, now_s: float, wall_s: float) -> None:
        lat_deg = msg.lat / 1e7
        lon_deg = msg.lon / 1e7
        alt_m = msg.alt / 1000.0
        if msg.lat == 0 and msg.lon == 0:
            return  # PX4 and ArduPilot send zeros before they have a position
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            self._drop(msg, f"lat/lon out of range ({lat_deg}, {lon_deg})", now_s)
            return
        if not -1000.0 < alt_m < 20000.0:
            self._drop(msg, f"altitude {alt_m} m out of range", now_s)
            return
        geo = GeoPoint(lat_deg, lon_deg, alt_m)
        enu = self.plane.to_enu(geo)
        vel = ned_to_enu(msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
        if not _finite(*enu, *vel):
            self._drop(msg, "non-finite position or velocity", now_s)
            return
        self.geo = geo
        self.relative_alt_m = msg.relative_alt / 1000.0
        self.enu_m = enu
        self.vel_enu_m_s = vel
        self.position_time_s = now_s
        self.position_wall_s = wall_s

    def on_attitude(self, msg: MAVLinkMessage, now_s: float) -> None:
        if not _finite(msg.yaw, msg.yawspeed) or abs(msg.yaw) > 2 * math.pi + 0.01:
            self._drop(msg, f"bad yaw {msg.yaw} / {msg.yawspeed}", now_s)
            return
        self.yaw_rad = yaw_ned_to_enu(float(msg.yaw))
        self.omega_rad_s = yaw_rate_ned_to_enu(float(msg.yawspeed))

    def on_sys_status(self, msg: MAVLinkMessage, now_s: float) -> None:
        self.sensors_present = int(msg.onboard_control_sensors_present)
        self.sensors_enabled = int(msg.onboard_control_sensors_enabled)
        self.sensors_health = int(msg.onboard_control_sensors_health)
        self.sys_status_seen = True
        if msg.battery_remaining >= 0:
            self.battery_remaining_frac = min(1.0, msg.battery_remaining / 100.0)
        if msg.voltage_battery not in (0, 0xFFFF):
            self.battery_voltage_v = msg.voltage_battery / 1000.0
        self._battery_current(int(msg.current_battery), now_s)

    def on_battery_status(self, msg: MAVLinkMessage, now_s: float) -> None:
        """BATTERY_STATUS (the first battery, id 0): remaining, current, consumed charge."""
        if int(msg.id) != 0:
            return
        if msg.battery_remaining >= 0:
            self.battery_remaining_frac = min(1.0, msg.battery_remaining / 100.0)
        if msg.current_consumed >= 0:  # -1: not measured
            self.battery_consumed_mah = float(msg.current_consumed)
        self._battery_current(int(msg.current_battery), now_s)

    def _battery_current(self, current_ca: int, now_s: float) -> None:
        """current_battery in cA; -1 when the autopilot does not measure it."""
        if current_ca >= 0:
            self.battery_current_a = current_ca / 100.0
            self.battery_time_s = now_s

    def on_extended_sys_state(self, msg: MAVLinkMessage, now_s: float) -> None:
        try:
            self.landed_state = LandedState(int(msg.landed_state))
        except ValueError:
            self._drop(msg, f"unknown landed_state {msg.landed_state}", now_s)

    def on_gps_raw_int(self, msg: MAVLinkMessage, now_s: float) -> None:
        self.gps_fix_type = int(msg.fix_type)

    def on_ekf_status_report(self, msg: MAVLinkMessage, now_s: float) -> None:
        self.ekf_flags = int(msg.flags)

    def on_home_position(self, msg: MAVLinkMessage, now_s: float) -> None:
        geo = self._geo_from_int(msg, msg.latitude, msg.longitude, msg.altitude, now_s)
        if geo is not None:
            self.home = geo

    def on_gps_global_origin(self, msg: MAVLinkMessage, now_s: float) -> None:
        geo = self._geo_from_int(msg, msg.latitude, msg.longitude, msg.altitude, now_s)
        if geo is not None:
            self.gps_origin = geo

    def _geo_from_int(
        self, msg: MAVLinkMessage, lat_e7: int, lon_e7: int, alt_mm: int, now_s: float
    ) -> GeoPoint | None:
        lat_deg, lon_deg = lat_e7 / 1e7, lon_e7 / 1e7
        if (lat_e7 == 0 and lon_e7 == 0) or not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180):
            self._drop(msg, f"no usable position ({lat_deg}, {lon_deg})", now_s)
            return None
        return GeoPoint(lat_deg, lon_deg, alt_mm / 1000.0)

    # -- derived -----------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> FlightMode:
        if self.autopilot is None:
            return FlightMode.OTHER
        return decode_mode(self.autopilot, self.custom_mode)

    @property
    def home_alt_m(self) -> float | None:
        """Home altitude (AMSL, m): HOME_POSITION, else GLOBAL_POSITION_INT alt - relative_alt."""
        if self.home is not None:
            return self.home.alt_m
        if self.geo is not None:
            return self.geo.alt_m - self.relative_alt_m
        return None

    def state(self, now_s: float) -> VehicleState:
        geo = self.geo
        x, y, z = self.enu_m
        vx, vy, vz = self.vel_enu_m_s
        return VehicleState(
            time_s=now_s,
            autopilot=self.autopilot,
            mode=self.mode,
            custom_mode=self.custom_mode,
            armed=self.armed,
            landed_state=self.landed_state,
            position_valid=geo is not None,
            x_m=x, y_m=y, z_m=z,
            vx_m_s=vx, vy_m_s=vy, vz_m_s=vz,
            yaw_rad=self.yaw_rad,
            omega_rad_s=self.omega_rad_s,
            lat_deg=geo.lat_deg if geo else math.nan,
            lon_deg=geo.lon_deg if geo else math.nan,
            alt_m=geo.alt_m if geo else math.nan,
            relative_alt_m=self.relative_alt_m,
            position_time_s=self.position_time_s,
            battery_remaining_frac=self.battery_remaining_frac,
            battery_voltage_v=self.battery_voltage_v,
            home=self.home,
            battery_current_a=self.battery_current_a,
            battery_consumed_mah=self.battery_consumed_mah,
            battery_time_s=self.battery_time_s,
        )

    def readiness(self, wall_s: float, *, position_max_age_s: float = 2.0) -> Readiness:
        """Every reason the vehicle cannot fly yet (empty when it can)."""
        reasons: list[str] = []
        if self.autopilot is None:
            reasons.append("no HEARTBEAT from a PX4 or ArduPilot autopilot")
        if self.geo is None:
            reasons.append("no position estimate (no usable GLOBAL_POSITION_INT)")
        elif wall_s - self.position_wall_s > position_max_age_s:
            reasons.append(f"position older than {position_max_age_s:.1f} s")
        if self.gps_fix_type is not None and self.gps_fix_type < GPS_FIX_TYPE_3D:
            reasons.append(f"GPS fix type {self.gps_fix_type} (need 3D, 3)")
        if not self.sys_status_seen:
            reasons.append("no SYS_STATUS (health) yet")
        else:
            for bit, name in SENSORS_REQUIRED.items():
                if (self.sensors_present & bit and self.sensors_enabled & bit
                        and not self.sensors_health & bit):
                    reasons.append(f"{name} unhealthy (SYS_STATUS)")
            if (self.sensors_present & MAV_SYS_STATUS_PREARM_CHECK
                    and not self.sensors_health & MAV_SYS_STATUS_PREARM_CHECK):
                reasons.append("pre-arm checks failing (SYS_STATUS)")
        if self.ekf_flags is not None:
            missing = EKF_REQUIRED & ~self.ekf_flags
            if missing or self.ekf_flags & (EKF_CONST_POS_MODE | EKF_UNINITIALIZED):
                reasons.append(f"EKF has no absolute position (flags 0x{self.ekf_flags:x})")
        if self.home is None and self.gps_origin is None:
            reasons.append("no home position or GPS origin")
        return Readiness(not reasons, tuple(reasons))
