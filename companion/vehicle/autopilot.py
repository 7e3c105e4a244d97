"""What the companion knows about each autopilot: detection from HEARTBEAT and its flight modes.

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
from dataclasses import dataclass

from swarmcore.errors import CommandUnsupported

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


# --- both ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ModeRequest:
    """DO_SET_MODE parameters that ask an autopilot for a mode, and the custom_mode to expect."""

    param1_base_mode: float
    param2_custom_mode: float
    param3_custom_submode: float
    expected_custom_mode: int


def decode_mode(autopilot: Autopilot, custom_mode: int) -> FlightMode:
    """The mode HEARTBEAT.custom_mode stands for on this autopilot."""
    if autopilot is Autopilot.PX4:
        return _decode_px4(custom_mode)
    return _COPTER_DECODE.get(custom_mode, FlightMode.OTHER)


def mode_request(autopilot: Autopilot, mode: FlightMode, *, armed: bool) -> ModeRequest:
    """DO_SET_MODE parameters for `mode`; CommandUnsupported when the autopilot has no such mode.

    The armed flag is kept in the base mode (as MAVSDK does), so a mode change never reads as a
    request to disarm.
    """
    base = float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0))
    if autopilot is Autopilot.PX4:
        pair = _PX4_REQUEST.get(mode)
        if pair is None:
            raise CommandUnsupported(MAV_CMD_DO_SET_MODE, result=3, result_name=f"PX4 {mode.name}")
        main_mode, sub_mode = pair
        return ModeRequest(base, float(main_mode), float(sub_mode), px4_custom_mode(*pair))
    number = _COPTER_REQUEST.get(mode)
    if number is None:
        raise CommandUnsupported(
            MAV_CMD_DO_SET_MODE, result=3, result_name=f"ArduPilot Copter {mode.name}"
        )
    return ModeRequest(base, float(number), 0.0, number)


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """A human name for a custom_mode, for logs: 'PX4 AUTO.LOITER', 'ArduCopter GUIDED'."""
    if autopilot is Autopilot.PX4:
        main_mode = (custom_mode >> 16) & 0xFF
        sub_mode = (custom_mode >> 24) & 0xFF
        mains = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                 7: "STABILIZED"}
        subs = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
        text = mains.get(main_mode, f"main{main_mode}")
        if main_mode == PX4_MAIN_AUTO:
            text += "." + subs.get(sub_mode, f"sub{sub_mode}")
        return f"PX4 {text}"
    names = {COPTER_STABILIZE: "STABILIZE", COPTER_ACRO: "ACRO", COPTER_ALT_HOLD: "ALT_HOLD",
             COPTER_AUTO: "AUTO", COPTER_GUIDED: "GUIDED", COPTER_LOITER: "LOITER",
             COPTER_RTL: "RTL", COPTER_LAND: "LAND", COPTER_POSHOLD: "POSHOLD",
             COPTER_BRAKE: "BRAKE", COPTER_SMART_RTL: "SMART_RTL"}
    return f"ArduCopter {names.get(custom_mode, str(custom_mode))}"
