"""What makes the stub look like PX4 or like ArduPilot Copter on the wire.

Mode numbers, how custom_mode is encoded, which modes need a position estimate, default
telemetry rates, the parameters modelled with their defaults, and the command results each
autopilot gives when it refuses. The vehicle logic (`vehicle.py`) asks these tables; it does not
test for the autopilot by name except through them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Literal

from swarmcore.mavlink import ARDUPILOT_UNSIGNED_ALLOWED, PX4_UNSIGNED_ALLOWED, mavlink2

AutopilotName = Literal["px4", "ardupilot"]


class Behaviour(enum.Enum):
    """What a flight mode does with the vehicle."""

    HOLD = "hold"  # keep position (manual modes without sticks behave the same)
    EXTERNAL = "external"  # follow setpoints (PX4 OFFBOARD, ArduPilot GUIDED)
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF (ArduPilot takes off inside GUIDED)
    LAND = "land"
    RTL = "rtl"
    UNMODELLED = "unmodelled"  # refused: AUTO mission execution, circle, ...


@dataclass(frozen=True, slots=True)
class FlightMode:
    name: str
    custom_mode: int
    behaviour: Behaviour
    needs_position: bool
    armable: bool = True


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4's HEARTBEAT custom_mode: (main_mode << 16) | (sub_mode << 24)."""
    return (main_mode << 16) | (sub_mode << 24)


_B = Behaviour
PX4_MODES: tuple[FlightMode, ...] = (
    FlightMode("MANUAL", px4_custom_mode(1), _B.HOLD, needs_position=False),
    FlightMode("ALTCTL", px4_custom_mode(2), _B.HOLD, needs_position=False),
    FlightMode("POSCTL", px4_custom_mode(3), _B.HOLD, needs_position=True),
    FlightMode("AUTO.READY", px4_custom_mode(4, 1), _B.HOLD, needs_position=True),
    FlightMode("AUTO.TAKEOFF", px4_custom_mode(4, 2), _B.TAKEOFF, needs_position=True),
    FlightMode("AUTO.LOITER", px4_custom_mode(4, 3), _B.HOLD, needs_position=True),
    FlightMode("AUTO.MISSION", px4_custom_mode(4, 4), _B.UNMODELLED, needs_position=True),
    FlightMode("AUTO.RTL", px4_custom_mode(4, 5), _B.RTL, needs_position=True, armable=False),
    FlightMode("AUTO.LAND", px4_custom_mode(4, 6), _B.LAND, needs_position=False, armable=False),
    FlightMode("ACRO", px4_custom_mode(5), _B.HOLD, needs_position=False),
    FlightMode("OFFBOARD", px4_custom_mode(6), _B.EXTERNAL, needs_position=True),
    FlightMode("STABILIZED", px4_custom_mode(7), _B.HOLD, needs_position=False),
)

ARDUPILOT_MODES: tuple[FlightMode, ...] = (
    FlightMode("STABILIZE", 0, _B.HOLD, needs_position=False),
    FlightMode("ACRO", 1, _B.HOLD, needs_position=False),
    FlightMode("ALT_HOLD", 2, _B.HOLD, needs_position=False),
    FlightMode("AUTO", 3, _B.UNMODELLED, needs_position=True),
    FlightMode("GUIDED", 4, _B.EXTERNAL, needs_position=True),
    FlightMode("LOITER", 5, _B.HOLD, needs_position=True),
    FlightMode("RTL", 6, _B.RTL, needs_position=True, armable=False),
    FlightMode("CIRCLE", 7, _B.UNMODELLED, needs_position=True),
    FlightMode("LAND", 9, _B.LAND, needs_position=False, armable=False),
    FlightMode("POSHOLD", 16, _B.HOLD, needs_position=True),
    FlightMode("BRAKE", 17, _B.HOLD, needs_position=True),
)


class ParamType(enum.IntEnum):
    INT32 = mavlink2.MAV_PARAM_TYPE_INT32
    REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    default: float
    ptype: ParamType
    min_value: float
    max_value: float
    doc: str


_I, _F = ParamType.INT32, ParamType.REAL32

# Parameters shared in meaning, named as each autopilot names them. Units as the autopilot uses.
PX4_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_OF_LOSS_T", 1.0, _F, 0.0, 60.0, "offboard loss timeout, s"),
    ParamSpec("COM_OBL_RC_ACT", 0, _I, 0, 7,
              "offboard loss: 0-2 (need RC: RTL here) 3 RTL, 4 land, 5 hold, 6-7 motors off"),
    ParamSpec("COM_DISARM_LAND", 2.0, _F, -1.0, 20.0, "auto-disarm after landing, s"),
    ParamSpec("COM_DISARM_PRFLT", 10.0, _F, -1.0, 60.0, "auto-disarm if not taking off, s"),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, _F, 0.0, 200.0, "default takeoff height, m"),
    ParamSpec("MPC_XY_VEL_MAX", 12.0, _F, 0.0, 20.0, "max horizontal speed, m/s"),
    ParamSpec("MPC_XY_CRUISE", 5.0, _F, 3.0, 20.0, "cruise speed (RTL), m/s"),
    ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, _F, 0.5, 8.0, "max climb rate, m/s"),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, _F, 0.5, 4.0, "max descent rate, m/s"),
    ParamSpec("MPC_LAND_SPEED", 0.7, _F, 0.6, 3.0, "final landing speed, m/s"),
    ParamSpec("MPC_LAND_ALT1", 10.0, _F, 0.0, 122.0, "slow down below this height, m"),
    ParamSpec("RTL_RETURN_ALT", 60.0, _F, 0.0, 150.0, "RTL return height, m"),
    ParamSpec("BAT_CRIT_THR", 0.07, _F, 0.05, 0.25, "battery fraction that triggers RTL"),
    ParamSpec("COM_LOW_BAT_ACT", 3, _I, 0, 3, "0 warn; else RTL at the critical level"),
    ParamSpec("GF_ACTION", 2, _I, 0, 5, "fence breach: 0 none, 1 warn, 2 hold, 3 RTL, 5 land"),
    ParamSpec("BAT1_CAPACITY", 3300.0, _F, 0.0, 1e6, "battery capacity, mAh"),
    ParamSpec("SYS_AUTOSTART", 4001, _I, 0, 9_999_999, "airframe (informational)"),
    # the velocity response (kinematics.PidResponse; docs/stub.md "Velocity response")
    ParamSpec("MPC_XY_VEL_P_ACC", 1.8, _F, 1.2, 5.0, "horizontal velocity P gain, 1/s"),
    ParamSpec("MPC_XY_VEL_I_ACC", 0.4, _F, 0.0, 60.0, "horizontal velocity I gain, 1/s^2"),
    ParamSpec("MPC_XY_VEL_D_ACC", 0.2, _F, 0.1, 2.0, "horizontal velocity D gain"),
    ParamSpec("MPC_Z_VEL_P_ACC", 4.0, _F, 2.0, 15.0, "vertical velocity P gain, 1/s"),
    ParamSpec("MPC_Z_VEL_I_ACC", 2.0, _F, 0.2, 3.0, "vertical velocity I gain, 1/s^2"),
    ParamSpec("MPC_Z_VEL_D_ACC", 0.0, _F, 0.0, 2.0, "vertical velocity D gain"),
    ParamSpec("MPC_TILTMAX_AIR", 45.0, _F, 20.0, 89.0, "maximum tilt in the air, deg"),
    ParamSpec("MPC_ACC_HOR", 3.0, _F, 2.0, 15.0, "auto modes: horizontal acceleration, m/s^2"),
    ParamSpec("MPC_ACC_UP_MAX", 4.0, _F, 2.0, 15.0, "auto modes: climb acceleration, m/s^2"),
    ParamSpec("MPC_ACC_DOWN_MAX", 3.0, _F, 2.0, 15.0, "auto modes: descent acceleration, m/s^2"),
    ParamSpec("MPC_JERK_AUTO", 4.0, _F, 1.0, 80.0, "auto modes: jerk, m/s^3"),
    ParamSpec("SIH_MASS", 1.0, _F, 0.0, 1e3, "SITL SIH airframe mass, kg"),
    ParamSpec("SIH_KDV", 1.0, _F, 0.0, 100.0, "SITL SIH linear drag, N/(m/s)"),
)

ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("GUID_TIMEOUT", 3.0, _F, 0.1, 5.0, "guided velocity target timeout, s"),
    ParamSpec("DISARM_DELAY", 10.0, _F, 0.0, 127.0, "auto-disarm on the ground, s"),
    ParamSpec("WPNAV_SPEED", 1000.0, _F, 10.0, 2000.0, "horizontal speed (RTL), cm/s"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, _F, 10.0, 1000.0, "climb rate, cm/s"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, _F, 10.0, 500.0, "descent rate, cm/s"),
    ParamSpec("LAND_SPEED", 50.0, _F, 30.0, 200.0, "final landing speed, cm/s"),
    ParamSpec("LAND_ALT_LOW", 1000.0, _F, 100.0, 10000.0, "slow down below, cm"),
    ParamSpec("RTL_ALT", 1500.0, _F, 200.0, 300000.0, "RTL return height, cm"),
    ParamSpec("BATT_CAPACITY", 3300.0, _F, 0.0, 1e6, "battery capacity, mAh"),
    ParamSpec("BATT_LOW_MAH", 660.0, _F, 0.0, 1e6, "remaining mAh that triggers the failsafe"),
    ParamSpec("BATT_LOW_VOLT", 10.5, _F, 0.0, 100.0, "voltage that triggers the failsafe, V"),
    ParamSpec("BATT_LOW_TIMER", 10.0, _I, 0, 120, "low voltage for this long triggers it, s"),
    ParamSpec("BATT_FS_LOW_ACT", 2, _I, 0, 5, "low battery: 0 none, 1 land, 2 RTL"),
    ParamSpec("FENCE_ENABLE", 0, _I, 0, 1, "fence enforced"),
    ParamSpec("FENCE_ACTION", 1, _I, 0, 5, "fence breach: 0 report, 1 RTL or land, 2 land"),
    ParamSpec("SYSID_THISMAV", 1, _I, 1, 255, "this vehicle's system id (read-only here)"),
    # the velocity response (kinematics.ShapedResponse; docs/stub.md "Velocity response")
    ParamSpec("WPNAV_ACCEL", 250.0, _F, 50.0, 500.0, "horizontal acceleration, cm/s^2"),
    ParamSpec("WPNAV_ACCEL_Z", 100.0, _F, 50.0, 500.0, "vertical acceleration, cm/s^2"),
    ParamSpec("PSC_JERK_XY", 5.0, _F, 1.0, 20.0, "horizontal jerk, m/s^3"),
    ParamSpec("PSC_JERK_Z", 5.0, _F, 5.0, 50.0, "vertical jerk, m/s^3"),
)


class Refusal(enum.IntEnum):
    """MAV_RESULT values."""

    ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = mavlink2.MAV_RESULT_DENIED
    UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
    FAILED = mavlink2.MAV_RESULT_FAILED
    IN_PROGRESS = mavlink2.MAV_RESULT_IN_PROGRESS


# Message id -> default rate in Hz on a fresh link. PX4 streams much by default (its onboard link
# profile, as on the SITL port 14540); ArduPilot streams almost nothing until asked (SRn_ = 0).
_M = mavlink2
PX4_DEFAULT_RATES_HZ: dict[int, float] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    _M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    _M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    _M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.2,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    _M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
ARDUPILOT_DEFAULT_RATES_HZ: dict[int, float] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    _M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
}

# ArduPilot's REQUEST_DATA_STREAM groups, restricted to the messages the stub models.
ARDUPILOT_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    _M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        _M.MAVLINK_MSG_ID_SYS_STATUS,
        _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
    _M.MAV_DATA_STREAM_POSITION: (
        _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    _M.MAV_DATA_STREAM_EXTRA1: (_M.MAVLINK_MSG_ID_ATTITUDE,),
    _M.MAV_DATA_STREAM_EXTRA3: (
        _M.MAVLINK_MSG_ID_SYSTEM_TIME,
        _M.MAVLINK_MSG_ID_BATTERY_STATUS,
        _M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    ),
}


@dataclass(frozen=True, slots=True)
class Personality:
    name: AutopilotName
    mav_autopilot: int
    modes: tuple[FlightMode, ...]
    params: tuple[ParamSpec, ...]
    default_rates_hz: dict[int, float]
    boot_mode: str
    hold_mode: str  # offboard loss / fence hold
    external_mode: str  # OFFBOARD or GUIDED
    land_mode: str
    rtl_mode: str
    takeoff_mode: str | None  # PX4 has its own takeoff mode; ArduPilot takes off in GUIDED
    not_ready_result: Refusal  # arming / mode change before the position estimate
    arm_refused_result: Refusal  # other arming refusals
    unsigned_allowed: frozenset[int] = field(default_factory=frozenset)
    param_bytewise: bool = False  # PX4 sends integer parameters bit-cast into the float field
    flight_sw_version: int = 0
    force_arm_magic: int = 21196  # COMPONENT_ARM_DISARM param2 that skips the arming checks
    # Boot timing, simulated seconds: when the EKF has an absolute position, and how long before
    # that the pre-arm health bit comes (see docs/stub.md, "Readiness").
    ready_after_s: float = 5.0
    prearm_lead_s: float = 0.0

    def mode_by_name(self, name: str) -> FlightMode:
        for mode in self.modes:
            if mode.name == name:
                return mode
        raise KeyError(name)

    def mode_by_custom(self, custom_mode: int) -> FlightMode | None:
        for mode in self.modes:
            if mode.custom_mode == custom_mode:
                return mode
        return None


PX4 = Personality(
    name="px4",
    mav_autopilot=mavlink2.MAV_AUTOPILOT_PX4,
    modes=PX4_MODES,
    params=PX4_PARAMS,
    default_rates_hz=PX4_DEFAULT_RATES_HZ,
    boot_mode="AUTO.LOITER",
    hold_mode="AUTO.LOITER",
    external_mode="OFFBOARD",
    land_mode="AUTO.LAND",
    rtl_mode="AUTO.RTL",
    takeoff_mode="AUTO.TAKEOFF",
    not_ready_result=Refusal.TEMPORARILY_REJECTED,
    arm_refused_result=Refusal.TEMPORARILY_REJECTED,
    unsigned_allowed=PX4_UNSIGNED_ALLOWED,
    param_bytewise=True,
    flight_sw_version=(1 << 24) | (14 << 16) | (0 << 8) | 255,
)

ARDUPILOT = Personality(
    name="ardupilot",
    mav_autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=ARDUPILOT_MODES,
    params=ARDUPILOT_PARAMS,
    default_rates_hz=ARDUPILOT_DEFAULT_RATES_HZ,
    boot_mode="STABILIZE",
    hold_mode="LOITER",
    external_mode="GUIDED",
    land_mode="LAND",
    rtl_mode="RTL",
    takeoff_mode=None,
    not_ready_result=Refusal.FAILED,
    arm_refused_result=Refusal.FAILED,
    unsigned_allowed=ARDUPILOT_UNSIGNED_ALLOWED,
    param_bytewise=False,
    flight_sw_version=(4 << 24) | (5 << 16) | (0 << 8) | 255,
    force_arm_magic=2989,  # GCS_Common.cpp magic_force_arm_value (21196 forces a disarm)
    # measured on ArduCopter SITL 4.7-dev at 1x: arming in GUIDED possible ~40 s after boot, the
    # pre-arm health bit ~18 s before that
    ready_after_s=40.0,
    prearm_lead_s=18.0,
)

PERSONALITIES: dict[str, Personality] = {"px4": PX4, "ardupilot": ARDUPILOT}
