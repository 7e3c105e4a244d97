"""The stub vehicle's state: its configuration, everything that changes as it flies, and the
quantities derived from them (readiness, battery, geodetic position, home, stopping point).

`Vehicle` holds data and answers questions; it decides nothing. The rules that change it live by
concern: `modes` (modes and arming), `setpoints` (targets and what each mode flies),
`failsafes`, `telemetry` (the messages it sends), `params` (the parameter protocol), `missions`;
`vehicle.VehicleCore` wires them to MAVLink messages and simulated time.
"""

from __future__ import annotations

import logging
import math
import random
from dataclasses import dataclass, field, replace

from sim_vehicle_stub.battery import BatteryModel, BatteryPack, FlightLoad
from sim_vehicle_stub.kinematics import (
    KinematicLimits,
    Kinematics,
    MotionCommand,
    PidResponse,
    Response,
    ShapedResponse,
    Vec3,
    VehicleState,
    WindModel,
)
from sim_vehicle_stub.missions import MissionStore
from sim_vehicle_stub.params import ParamStore
from sim_vehicle_stub.personality import PERSONALITIES, AutopilotName, FlightMode, Personality
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.logsetup import RateLimitedLog
from swarmcore.mavlink import MAVLinkMessage

_log = logging.getLogger("sim_vehicle_stub.vehicle")


def finite(*values: float) -> bool:
    """All finite (a MAVLink field may carry NaN or infinity)."""
    return all(math.isfinite(v) for v in values)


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
    battery: BatteryModel = field(default_factory=BatteryModel)
    # the autopilots' velocity response (kinematics.ShapedResponse / PidResponse); off: the
    # plain first-order lag of `limits`
    realistic_response: bool = True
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
class Setpoint:
    """The target being flown in OFFBOARD/GUIDED."""

    command: MotionCommand
    is_velocity: bool
    time_s: float


class Vehicle:
    """One simulated vehicle's state. See the module docstring."""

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
        self.home_changed = False  # set when home moved; the core announces it
        self.home_set_s = now_s + self.ready_after_s  # when home was set (HOME_POSITION time)
        wind = (
            WindModel(config.wind_speed_m_s, config.wind_seed)
            if config.wind_speed_m_s > 0.0 else None
        )
        self.kin = Kinematics(self.limits_from_params(), wind,
                              response=self.response_from_params(),
                              auto_response=self.auto_response_from_params())
        self.missions = MissionStore(self.sysid, self.compid, self.plane)
        self.counters = Counters()
        self.boot_s = now_s
        self.last_step_s = now_s
        self.armed = False
        self.mode: FlightMode = self.personality.mode_by_name(self.personality.boot_mode)
        self.hold_target: Vec3 = (0.0, 0.0, 0.0)
        self.hold_braked = True  # False: braking to hold_target (its stopping point) first
        self.hold_yaw_rad = 0.0
        self.setpoint: Setpoint | None = None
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
        self.battery = BatteryPack(self.battery_capacity_mah())
        self.low_battery_latched = False
        self.low_voltage_since_s: float | None = None
        self.fence_breached = False
        self.broadcasts: list[MAVLinkMessage] = []  # for every peer, sent at the next step
        self.gps_rng = random.Random(config.gps_seed)
        self.gps_offset: Vec3 = (0.0, 0.0, 0.0)
        self.geodetic_cache: tuple[Vec3, GeoPoint] | None = None
        # keyed on wall time, so the logs stay sparse at any speed-up
        self.badlog = RateLimitedLog(_log, period_s=5.0)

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

    def limits_from_params(self) -> KinematicLimits:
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

    def response_from_params(self) -> Response | None:
        """The personality's velocity response from its parameters (None: the plain lag of
        `StubConfig.limits`, when `StubConfig.realistic_response` is off)."""
        if not self.config.realistic_response:
            return None
        p = self.params
        if self.personality.name == "px4":
            mass_kg = p["SIH_MASS"]
            return PidResponse(
                p_xy_1_s=p["MPC_XY_VEL_P_ACC"], i_xy_1_s2=p["MPC_XY_VEL_I_ACC"],
                d_xy=p["MPC_XY_VEL_D_ACC"], p_z_1_s=p["MPC_Z_VEL_P_ACC"],
                i_z_1_s2=p["MPC_Z_VEL_I_ACC"], d_z=p["MPC_Z_VEL_D_ACC"],
                max_accel_xy_m_s2=9.81 * math.tan(math.radians(p["MPC_TILTMAX_AIR"])),
                drag_1_s=p["SIH_KDV"] / mass_kg if mass_kg > 0.0 else 0.0,
            )
        return ShapedResponse(
            accel_xy_m_s2=p["WPNAV_ACCEL"] / 100.0, jerk_xy_m_s3=p["PSC_JERK_XY"],
            accel_z_m_s2=p["WPNAV_ACCEL_Z"] / 100.0, jerk_z_m_s3=p["PSC_JERK_Z"],
        )

    def auto_response_from_params(self) -> Response | None:
        """PX4's own modes (take-off, holds, RTL, land) fly a jerk-limited trajectory
        (MPC_ACC_HOR, MPC_JERK_AUTO, MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX); ArduPilot's modes are
        shaped as its GUIDED targets are (None: the same response)."""
        if not self.config.realistic_response or self.personality.name != "px4":
            return None
        p = self.params
        return ShapedResponse(
            accel_xy_m_s2=p["MPC_ACC_HOR"], jerk_xy_m_s3=p["MPC_JERK_AUTO"],
            accel_z_m_s2=min(p["MPC_ACC_UP_MAX"], p["MPC_ACC_DOWN_MAX"]),
            jerk_z_m_s3=p["MPC_JERK_AUTO"],
        )

    def p(self, px4_name: str, ardupilot_name: str, ardupilot_scale: float = 1.0) -> float:
        if self.personality.name == "px4":
            return self.params[px4_name]
        return self.params[ardupilot_name] * ardupilot_scale

    def battery_capacity_mah(self) -> float:
        return self.p("BAT1_CAPACITY", "BATT_CAPACITY")

    @property
    def consumed_mah(self) -> float:
        return self.battery.consumed_mah

    def battery_remaining(self) -> float:
        self.battery.capacity_mah = self.battery_capacity_mah()  # BATT_CAPACITY may change
        return self.battery.remaining_fraction()

    def battery_load(self) -> FlightLoad:
        s = self.state
        return FlightLoad(armed=self.armed, on_ground=s.on_ground,
                          speed_xy_m_s=math.hypot(s.vn_m_s, s.ve_m_s), climb_m_s=-s.vd_m_s)

    def battery_current_a(self) -> float:
        return self.config.battery.current_a(self.battery_load())

    def battery_voltage_v(self) -> float:
        self.battery.capacity_mah = self.battery_capacity_mah()
        return self.battery.voltage_v(self.config.battery, self.battery_current_a())

    def offboard_available(self, now_s: float) -> bool:
        """PX4's offboard signal (OffboardChecks, offboardCheck.cpp): one valid setpoint newer
        than COM_OF_LOSS_T, and the local position/velocity it needs is valid."""
        last = self.last_setpoint_s
        return (last is not None and now_s < last + self.params["COM_OF_LOSS_T"]
                and self.ready(now_s))

    def stopping_point(self) -> Vec3:
        """Where the vehicle comes to rest if it brakes now (the hold point of a hold)."""
        s = self.state
        if s.on_ground:
            return (s.north_m, s.east_m, 0.0)
        rest = self.kin.rest_offset_m()
        if rest is not None:
            return (s.north_m + rest[0], s.east_m + rest[1], min(0.0, s.down_m + rest[2]))
        speed = math.sqrt(s.vn_m_s**2 + s.ve_m_s**2 + s.vd_m_s**2)
        lead_s = self.kin.stopping_lead_s(speed)
        return (s.north_m + s.vn_m_s * lead_s, s.east_m + s.ve_m_s * lead_s,
                min(0.0, s.down_m + s.vd_m_s * lead_s))

    def fence_enabled(self) -> bool:
        if self.missions.fence.empty:
            return False
        if self.personality.name == "px4":
            return self.params["GF_ACTION"] != 0
        return self.params["FENCE_ENABLE"] == 1

    def update_gps_noise(self, dt_s: float) -> None:
        sigma = self.config.gps_noise_m
        if sigma <= 0.0:
            return
        decay = math.exp(-dt_s / 2.0)
        spread = sigma * math.sqrt(1.0 - decay * decay)
        n, e, d = self.gps_offset
        self.gps_offset = (
            decay * n + spread * self.gps_rng.gauss(),
            decay * e + spread * self.gps_rng.gauss(),
            decay * d + 1.5 * spread * self.gps_rng.gauss(),
        )

    def geodetic(self, north_m: float, east_m: float, down_m: float) -> GeoPoint:
        """The geodetic point of a local NED position about the EKF origin (the last answer is
        reused). The altitude is the origin's minus down, with no curvature term, as the
        autopilots compute it from their EKF's vertical position (a point on the tangent plane
        10 km away would otherwise read 8 m higher)."""
        key = (north_m, east_m, down_m)
        if self.geodetic_cache is not None and self.geodetic_cache[0] == key:
            return self.geodetic_cache[1]
        flat = self.plane.to_geodetic(east_m, north_m, 0.0)
        point = GeoPoint(flat.lat_deg, flat.lon_deg, self.origin.alt_m - down_m)
        self.geodetic_cache = (key, point)
        return point

    def home_point(self) -> GeoPoint:
        """Home, geodetic (altitude above mean sea level, as --home gives the origin's)."""
        return self.geodetic(*self.home_ned)

    def height_above_home_m(self) -> float:
        return self.home_ned[2] - self.state.down_m

    def rtl_down_m(self) -> float:
        return self.home_ned[2] - self.rtl_height_m

    def reported_position_ned_m(self) -> Vec3:
        s = self.state
        n, e, d = self.gps_offset
        return (s.north_m + n, s.east_m + e, s.down_m + d)
