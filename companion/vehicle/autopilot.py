"""What the companion knows about each autopilot: detection from HEARTBEAT, its flight modes, and
one strategy object per stack (`Px4`, `ArduCopter`) that holds every difference the companion
has to respect (mode numbers, how a take-off is commanded, what must stream first, how control is
taken), so that the adapter and the agent never branch on the autopilot.

This is the companion's own knowledge of PX4 and ArduPilot Copter, written from their public
documentation (PX4 `px4_custom_mode.h`, ArduCopter `mode.h`); it shares nothing with the stub
vehicle, so that tests of the companion against the stub check two independent readings.

PX4 packs its mode into HEARTBEAT.custom_mode as ``(main_mode << 16) | (sub_mode << 24)``;
DO_SET_MODE takes ``param1 = base mode (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)``,
``param2 = main mode`` and ``param3 = sub mode``. ArduPilot Copter puts its mode number directly in
custom_mode, and DO_SET_MODE takes ``param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` and
``param2 = mode number``.
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from swarmcore.errors import CommandUnsupported, LinkError

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_CMD_DO_SET_MODE = 176


class Autopilot(enum.Enum):
    """The autopilot firmware on the other end of the link."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class FlightMode(enum.Enum):
    """Modes the companion reasons about, whatever the autopilot calls them.

    OFFBOARD means "follow the companion's setpoints": PX4 OFFBOARD, ArduPilot GUIDED.
    HOLD is PX4 AUTO.LOITER and ArduPilot LOITER. POSITION is PX4 POSCTL and ArduPilot POSHOLD
    (pilot-driven position modes: decoded, never requested).
    """

    OFFBOARD = "offboard"
    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"
    TAKEOFF = "takeoff"
    MISSION = "mission"
    POSITION = "position"
    ALTITUDE = "altitude"
    MANUAL = "manual"
    OTHER = "other"


def detect_autopilot(autopilot_field: int) -> Autopilot | None:
    """The autopilot named by HEARTBEAT.autopilot, or None for anything else (GCS, camera...)."""
    if autopilot_field == MAV_AUTOPILOT_PX4:
        return Autopilot.PX4
    if autopilot_field == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return Autopilot.ARDUPILOT
    return None


# --- PX4 -------------------------------------------------------------------------------------
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7

PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode for a PX4 main/sub mode pair."""
    return (main_mode << 16) | (sub_mode << 24)


_PX4_REQUEST: dict[FlightMode, tuple[int, int]] = {
    FlightMode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
    FlightMode.HOLD: (PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    FlightMode.RTL: (PX4_MAIN_AUTO, PX4_AUTO_RTL),
    FlightMode.LAND: (PX4_MAIN_AUTO, PX4_AUTO_LAND),
    FlightMode.TAKEOFF: (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    FlightMode.MISSION: (PX4_MAIN_AUTO, PX4_AUTO_MISSION),
}

_PX4_AUTO_DECODE: dict[int, FlightMode] = {
    PX4_AUTO_TAKEOFF: FlightMode.TAKEOFF,
    PX4_AUTO_LOITER: FlightMode.HOLD,
    PX4_AUTO_MISSION: FlightMode.MISSION,
    PX4_AUTO_RTL: FlightMode.RTL,
    PX4_AUTO_LAND: FlightMode.LAND,
}

_PX4_MAIN_DECODE: dict[int, FlightMode] = {
    PX4_MAIN_MANUAL: FlightMode.MANUAL,
    PX4_MAIN_STABILIZED: FlightMode.MANUAL,
    PX4_MAIN_ACRO: FlightMode.MANUAL,
    PX4_MAIN_ALTCTL: FlightMode.ALTITUDE,
    PX4_MAIN_POSCTL: FlightMode.POSITION,
    PX4_MAIN_OFFBOARD: FlightMode.OFFBOARD,
}


def _decode_px4(custom_mode: int) -> FlightMode:
    main_mode = (custom_mode >> 16) & 0xFF
    sub_mode = (custom_mode >> 24) & 0xFF
    if main_mode == PX4_MAIN_AUTO:
        return _PX4_AUTO_DECODE.get(sub_mode, FlightMode.OTHER)
    return _PX4_MAIN_DECODE.get(main_mode, FlightMode.OTHER)


# --- ArduPilot Copter ------------------------------------------------------------------------
COPTER_STABILIZE = 0
COPTER_ACRO = 1
COPTER_ALT_HOLD = 2
COPTER_AUTO = 3
COPTER_GUIDED = 4
COPTER_LOITER = 5
COPTER_RTL = 6
COPTER_LAND = 9
COPTER_POSHOLD = 16
COPTER_BRAKE = 17
COPTER_SMART_RTL = 21

_COPTER_REQUEST: dict[FlightMode, int] = {
    FlightMode.OFFBOARD: COPTER_GUIDED,
    FlightMode.HOLD: COPTER_LOITER,
    FlightMode.RTL: COPTER_RTL,
    FlightMode.LAND: COPTER_LAND,
    FlightMode.MISSION: COPTER_AUTO,
}

_COPTER_DECODE: dict[int, FlightMode] = {
    COPTER_STABILIZE: FlightMode.MANUAL,
    COPTER_ACRO: FlightMode.MANUAL,
    COPTER_ALT_HOLD: FlightMode.ALTITUDE,
    COPTER_AUTO: FlightMode.MISSION,
    COPTER_GUIDED: FlightMode.OFFBOARD,
    COPTER_LOITER: FlightMode.HOLD,
    COPTER_BRAKE: FlightMode.HOLD,
    COPTER_RTL: FlightMode.RTL,
    COPTER_SMART_RTL: FlightMode.RTL,
    COPTER_LAND: FlightMode.LAND,
    COPTER_POSHOLD: FlightMode.POSITION,
}


# --- the strategies --------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ModeRequest:
    """DO_SET_MODE parameters that ask an autopilot for a mode, and the custom_mode to expect."""

    param1_base_mode: float
    param2_custom_mode: float
    param3_custom_submode: float
    expected_custom_mode: int


def _base_mode(armed: bool) -> float:
    # The armed flag is kept in the base mode (as MAVSDK does), so a mode change never reads as a
    # request to disarm.
    return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0))


class AutopilotStrategy(ABC):
    """One autopilot stack as the companion must treat it."""

    autopilot: Autopilot
    extra_rates_hz: Mapping[str, float] = {}
    """Telemetry this stack needs asked for beyond the common set (Hz)."""
    setpoint_before_offboard: bool = False
    """The stack accepts OFFBOARD only with a setpoint already streaming (PX4)."""
    stall_hold_gap_s: float | None = None
    """A setpoint gap this long may make the stack switch to HOLD by itself (its answer to our
    stalled stream); None: a stalled stream never changes the mode, so a HOLD is somebody's."""
    force_arm_magic: float = 21196.0
    """ARM_DISARM param2 that skips the pre-arm checks when arming (tests only)."""
    force_disarm_magic: float = 21196.0
    """... and that disarms in the air."""

    @abstractmethod
    def decode_mode(self, custom_mode: int) -> FlightMode:
        """The mode HEARTBEAT.custom_mode stands for."""

    @abstractmethod
    def mode_request(self, mode: FlightMode, *, armed: bool) -> ModeRequest:
        """DO_SET_MODE parameters for `mode`; CommandUnsupported when there is no such mode."""

    @abstractmethod
    def mode_name(self, custom_mode: int) -> str:
        """A human name for a custom_mode, for logs."""

    @abstractmethod
    def takeoff_params(self, height_m: float, home_alt_amsl_m: float | None) -> tuple[float, ...]:
        """MAV_CMD_NAV_TAKEOFF's seven parameters for a climb to `height_m` above home."""

    @abstractmethod
    async def take_control(self, vehicle: VehicleControl, height_m: float) -> None:
        """Arm if needed and put the vehicle under the companion's setpoints (from the ground:
        airborne at `height_m` above home, or climbing there under the setpoints)."""


class VehicleControl(Protocol):
    """What a strategy may ask of the vehicle adapter while it takes control."""

    @property
    def armed(self) -> bool: ...
    @property
    def in_air(self) -> bool: ...
    async def set_mode(self, mode: FlightMode) -> object: ...
    async def arm(self) -> object: ...
    async def takeoff(self, height_m: float) -> object: ...
    async def start_offboard(self) -> object: ...
    async def wait_altitude(self, height_m: float, timeout_s: float) -> None: ...


class Px4(AutopilotStrategy):
    """PX4: OFFBOARD with a setpoint streaming first; it leaves the ground on velocity setpoints;
    NAV_TAKEOFF's param7 is an altitude above mean sea level."""

    autopilot = Autopilot.PX4
    setpoint_before_offboard = True
    stall_hold_gap_s = 0.5  # half COM_OF_LOSS_T (1 s, deploy/px4-params.txt; then COM_OBL_RC_ACT,
    # which deploy/ sets to Hold): the gap PX4 sees also holds the link's and its own delays,
    # which the companion's count of its sends cannot see (0.8 s missed a real failsafe hold)

    def decode_mode(self, custom_mode: int) -> FlightMode:
        return _decode_px4(custom_mode)

    def mode_request(self, mode: FlightMode, *, armed: bool) -> ModeRequest:
        pair = _PX4_REQUEST.get(mode)
        if pair is None:
            raise CommandUnsupported(MAV_CMD_DO_SET_MODE, result=3, result_name=f"PX4 {mode.name}")
        main_mode, sub_mode = pair
        return ModeRequest(_base_mode(armed), float(main_mode), float(sub_mode),
                           px4_custom_mode(*pair))

    def mode_name(self, custom_mode: int) -> str:
        main_mode = (custom_mode >> 16) & 0xFF
        sub_mode = (custom_mode >> 24) & 0xFF
        mains = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                 7: "STABILIZED"}
        subs = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
        text = mains.get(main_mode, f"main{main_mode}")
        if main_mode == PX4_MAIN_AUTO:
            text += "." + subs.get(sub_mode, f"sub{sub_mode}")
        return f"PX4 {text}"

    def takeoff_params(self, height_m: float, home_alt_amsl_m: float | None) -> tuple[float, ...]:
        if home_alt_amsl_m is None:
            raise LinkError("no home altitude yet: wait until the vehicle is ready")
        nan = math.nan
        return (-1.0, 0.0, 0.0, nan, nan, nan, home_alt_amsl_m + height_m)

    async def take_control(self, vehicle: VehicleControl, height_m: float) -> None:
        await vehicle.start_offboard()  # a setpoint first, then OFFBOARD
        if not vehicle.armed:
            await vehicle.arm()


class ArduCopter(AutopilotStrategy):
    """ArduPilot Copter: GUIDED; it does not leave the ground on velocity targets, so from the
    ground it is GUIDED, arm, NAV_TAKEOFF (param7 = height above home), then the setpoints
    (a velocity target ends the take-off). EKF_STATUS_REPORT tells whether it has a position."""

    autopilot = Autopilot.ARDUPILOT
    # stall_hold_gap_s stays None: on GUID_TIMEOUT ArduCopter stops but stays in GUIDED
    extra_rates_hz: Mapping[str, float] = {"EKF_STATUS_REPORT": 2.0}
    force_arm_magic = 2989.0  # AP_Arming: 2989 forces arming, 21196 forces disarming
    takeoff_wait_s = 60.0

    def decode_mode(self, custom_mode: int) -> FlightMode:
        return _COPTER_DECODE.get(custom_mode, FlightMode.OTHER)

    def mode_request(self, mode: FlightMode, *, armed: bool) -> ModeRequest:
        number = _COPTER_REQUEST.get(mode)
        if number is None:
            raise CommandUnsupported(
                MAV_CMD_DO_SET_MODE, result=3, result_name=f"ArduPilot Copter {mode.name}"
            )
        return ModeRequest(_base_mode(armed), float(number), 0.0, number)

    def mode_name(self, custom_mode: int) -> str:
        names = {COPTER_STABILIZE: "STABILIZE", COPTER_ACRO: "ACRO", COPTER_ALT_HOLD: "ALT_HOLD",
                 COPTER_AUTO: "AUTO", COPTER_GUIDED: "GUIDED", COPTER_LOITER: "LOITER",
                 COPTER_RTL: "RTL", COPTER_LAND: "LAND", COPTER_POSHOLD: "POSHOLD",
                 COPTER_BRAKE: "BRAKE", COPTER_SMART_RTL: "SMART_RTL"}
        return f"ArduCopter {names.get(custom_mode, str(custom_mode))}"

    def takeoff_params(self, height_m: float, home_alt_amsl_m: float | None) -> tuple[float, ...]:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, height_m)

    async def take_control(self, vehicle: VehicleControl, height_m: float) -> None:
        if vehicle.in_air:
            await vehicle.start_offboard()
            return
        await vehicle.set_mode(FlightMode.OFFBOARD)  # GUIDED
        if not vehicle.armed:
            await vehicle.arm()
        await vehicle.takeoff(height_m)
        await vehicle.wait_altitude(min(2.0, height_m * 0.5), self.takeoff_wait_s)


STRATEGIES: Mapping[Autopilot, AutopilotStrategy] = {
    Autopilot.PX4: Px4(),
    Autopilot.ARDUPILOT: ArduCopter(),
}


def strategy_for(autopilot: Autopilot) -> AutopilotStrategy:
    return STRATEGIES[autopilot]


def decode_mode(autopilot: Autopilot, custom_mode: int) -> FlightMode:
    """The mode HEARTBEAT.custom_mode stands for on this autopilot."""
    return STRATEGIES[autopilot].decode_mode(custom_mode)


def mode_request(autopilot: Autopilot, mode: FlightMode, *, armed: bool) -> ModeRequest:
    """DO_SET_MODE parameters for `mode` on this autopilot."""
    return STRATEGIES[autopilot].mode_request(mode, armed=armed)


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """A human name for a custom_mode, for logs: 'PX4 AUTO.LOITER', 'ArduCopter GUIDED'."""
    return STRATEGIES[autopilot].mode_name(custom_mode)
