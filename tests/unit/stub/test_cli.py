"""The stub's command line: the boot-timing defaults are the personality's real ones."""

from __future__ import annotations

import pytest

from sim_vehicle_stub.cli import build_parser, config_from_args
from sim_vehicle_stub.vehicle import VehicleCore
from swarmcore.errors import ConfigError


def _core(*argv: str) -> VehicleCore:
    config, _ = config_from_args(build_parser().parse_args(list(argv)))
    return VehicleCore(config, now_s=0.0)


def test_boot_timing_defaults_per_autopilot():
    ardupilot = _core("--autopilot", "ardupilot", "--link", "tcpin:127.0.0.1:5760")
    assert (ardupilot.vehicle.prearm_after_s, ardupilot.vehicle.ready_after_s) == (22.0, 40.0)
    px4 = _core("--autopilot", "px4")
    assert (px4.vehicle.prearm_after_s, px4.vehicle.ready_after_s) == (5.0, 5.0)
    quick = _core("--autopilot", "ardupilot", "--ready-after-s", "2", "--prearm-after-s", "1")
    assert (quick.vehicle.prearm_after_s, quick.vehicle.ready_after_s) == (1.0, 2.0)


def test_home_altitude_is_above_mean_sea_level():
    core = _core("--home", "42.6285,13.2863,950")
    assert core.vehicle.origin.alt_m == 950.0 and core.vehicle.home_point().alt_m == 950.0


def test_px4_only_options_are_refused_for_ardupilot():
    with pytest.raises(ConfigError):
        _core("--autopilot", "ardupilot", "--px4-set-mode-double-ack")
