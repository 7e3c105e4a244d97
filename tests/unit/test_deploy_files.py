"""The field configurations in deploy/ load with the programs' own validators."""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest

from companion.cli import main as companion_main
from companion.config import load_config
from swarmcore.bus import BusConfig

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_companion_yaml_is_a_valid_configuration() -> None:
    config = load_config(DEPLOY / "companion.yaml", {})
    assert config.link == "/dev/ttyAMA0,921600"
    assert config.bus.multicast_scouting and config.bus.multicast_interface == "wlan0"
    assert config.wait_for_start


@pytest.mark.parametrize("name", ["bus-field-peer.yaml", "bus-ground-router.yaml"])
def test_bus_files_are_valid(name: str) -> None:
    config = BusConfig.from_file(DEPLOY / name)
    assert config.listen and config.to_zenoh() is not None


def test_the_service_runs_flags_the_companion_knows(capsys: pytest.CaptureFixture[str]) -> None:
    unit = (DEPLOY / "sar-companion.service").read_text()
    exec_line = next(line for line in unit.splitlines() if line.startswith("ExecStart="))
    argv = shlex.split(exec_line.removeprefix("ExecStart="))[1:]
    # The flags parse (argparse would exit); the configuration file is what is missing here.
    assert not Path("/etc/sar/companion.yaml").exists()
    assert companion_main(argv) == 2
    assert "/etc/sar/companion.yaml" in capsys.readouterr().err


def _params(path: Path) -> dict[str, float]:
    """NAME VALUE lines (PX4 text) or NAME,VALUE / NAME VALUE (ArduPilot .parm); # comments."""
    out: dict[str, float] = {}
    for line in path.read_text().splitlines():
        words = line.split("#", 1)[0].replace(",", " ").split()
        if len(words) >= 2:
            out[words[0]] = float(words[1])
    return out


@pytest.mark.parametrize(("autopilot", "name"), [("px4", "px4-params.txt"),
                                                  ("ardupilot", "ardupilot-params.parm")])
def test_the_simulation_flies_the_failsafe_choices_deploy_sets(autopilot: str, name: str) -> None:
    from groundstation.scenario import VEHICLE_PARAMS

    deployed = _params(DEPLOY / name)
    for param, value in VEHICLE_PARAMS[autopilot].items():
        assert deployed[param] == value, f"{param}: simulate {value}, {name} {deployed[param]}"


def test_the_simulated_drones_are_the_10_ah_profile_deploy_ships() -> None:
    from groundstation.planning.energy import load_profile
    from groundstation.scenario import SIM_VEHICLE

    assert load_profile(DEPLOY / "vehicles" / "quad-10ah.yaml") == SIM_VEHICLE
