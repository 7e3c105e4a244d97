"""Mode encoding for both autopilots, checked against the numbers the autopilots publish."""

from __future__ import annotations

import pytest

from companion.vehicle.autopilot import (
    Autopilot,
    FlightMode,
    decode_mode,
    detect_autopilot,
    mode_name,
    mode_request,
)
from swarmcore.errors import CommandUnsupported

# Written out by hand from PX4's px4_custom_mode.h: (main << 16) | (sub << 24).
PX4_OFFBOARD = 393216  # main 6
PX4_POSCTL = 196608  # main 3
PX4_AUTO_LOITER = 50593792  # main 4, sub 3
PX4_AUTO_RTL = 84148224  # main 4, sub 5
PX4_AUTO_LAND = 100925440  # main 4, sub 6
PX4_AUTO_TAKEOFF = 33816576  # main 4, sub 2


def test_detection_from_heartbeat_autopilot_field() -> None:
    assert detect_autopilot(12) is Autopilot.PX4
    assert detect_autopilot(3) is Autopilot.ARDUPILOT
    assert detect_autopilot(8) is None  # MAV_AUTOPILOT_INVALID: a GCS or companion
    assert detect_autopilot(0) is None


@pytest.mark.parametrize(
    ("custom_mode", "mode"),
    [
        (PX4_OFFBOARD, FlightMode.OFFBOARD),
        (PX4_POSCTL, FlightMode.POSITION),
        (PX4_AUTO_LOITER, FlightMode.HOLD),
        (PX4_AUTO_RTL, FlightMode.RTL),
        (PX4_AUTO_LAND, FlightMode.LAND),
        (PX4_AUTO_TAKEOFF, FlightMode.TAKEOFF),
        (0x00010000, FlightMode.MANUAL),
        (0x00FF0000, FlightMode.OTHER),
    ],
)
def test_px4_decoding(custom_mode: int, mode: FlightMode) -> None:
    assert decode_mode(Autopilot.PX4, custom_mode) is mode


@pytest.mark.parametrize(
    ("custom_mode", "mode"),
    [(4, FlightMode.OFFBOARD), (5, FlightMode.HOLD), (6, FlightMode.RTL), (9, FlightMode.LAND),
     (0, FlightMode.MANUAL), (16, FlightMode.POSITION), (3, FlightMode.MISSION),
     (99, FlightMode.OTHER)],
)
def test_ardupilot_copter_decoding(custom_mode: int, mode: FlightMode) -> None:
    assert decode_mode(Autopilot.ARDUPILOT, custom_mode) is mode


@pytest.mark.parametrize(
    ("mode", "main", "sub", "expected"),
    [
        (FlightMode.OFFBOARD, 6, 0, PX4_OFFBOARD),
        (FlightMode.HOLD, 4, 3, PX4_AUTO_LOITER),
        (FlightMode.RTL, 4, 5, PX4_AUTO_RTL),
        (FlightMode.LAND, 4, 6, PX4_AUTO_LAND),
    ],
)
def test_px4_do_set_mode_parameters(mode: FlightMode, main: int, sub: int, expected: int) -> None:
    request = mode_request(Autopilot.PX4, mode, armed=False)
    assert (request.param1_base_mode, request.param2_custom_mode, request.param3_custom_submode) \
        == (1.0, float(main), float(sub))
    assert request.expected_custom_mode == expected
    assert decode_mode(Autopilot.PX4, request.expected_custom_mode) is mode


@pytest.mark.parametrize(
    ("mode", "number"),
    [(FlightMode.OFFBOARD, 4), (FlightMode.HOLD, 5), (FlightMode.RTL, 6), (FlightMode.LAND, 9)],
)
def test_ardupilot_do_set_mode_parameters(mode: FlightMode, number: int) -> None:
    request = mode_request(Autopilot.ARDUPILOT, mode, armed=False)
    assert (request.param1_base_mode, request.param2_custom_mode) == (1.0, float(number))
    assert request.expected_custom_mode == number


def test_armed_flag_is_kept_in_the_base_mode() -> None:
    assert mode_request(Autopilot.PX4, FlightMode.OFFBOARD, armed=True).param1_base_mode == 129.0
    assert mode_request(Autopilot.ARDUPILOT, FlightMode.RTL, armed=True).param1_base_mode == 129.0


def test_modes_an_autopilot_lacks_are_unsupported() -> None:
    with pytest.raises(CommandUnsupported):
        mode_request(Autopilot.ARDUPILOT, FlightMode.TAKEOFF, armed=True)
    with pytest.raises(CommandUnsupported):
        mode_request(Autopilot.PX4, FlightMode.POSITION, armed=True)


def test_mode_names_for_logs() -> None:
    assert mode_name(Autopilot.PX4, PX4_AUTO_LOITER) == "PX4 AUTO.LOITER"
    assert mode_name(Autopilot.PX4, PX4_OFFBOARD) == "PX4 OFFBOARD"
    assert mode_name(Autopilot.ARDUPILOT, 4) == "ArduCopter GUIDED"
