"""The field configurations in deploy/ load with the programs' own validators; the README's
install steps leave keys 0600 and configurations 0640; the systemd unit verifies."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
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


# --- The install steps of deploy/README.md and the systemd unit ---------------------------------

README = DEPLOY / "README.md"
UNIT = DEPLOY / "sar-companion.service"
UNIT_DEST = "/etc/systemd/system/sar-companion.service"
OPERATORS = {"&&", "||", ";", "|", "&"}


def _readme_commands() -> list[list[str]]:
    """Every command of the README's bash blocks as argv (comments dropped, `sudo` stripped,
    continuations joined, split at && || ; | &). A redirection fails the test: a file made by
    `>` (or `tee`) takes the umask's mode, 0644, world-readable."""
    commands: list[list[str]] = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(), re.DOTALL):
        for line in block.replace("\\\n", " ").splitlines():
            lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
            lexer.whitespace_split = True
            current: list[str] = []
            for token in lexer:
                redirection = re.fullmatch(r"[0-9]*[<>][<>&|]*", token)
                assert not redirection, f"README: a redirection ({token}) in {line!r}"
                if token in OPERATORS:
                    commands.append(current)
                    current = []
                else:
                    current.append(token)
            commands.append(current)
    stripped = [c[1:] if c[:1] == ["sudo"] else c for c in commands]
    return [c for c in stripped if c]


@dataclass(frozen=True)
class Installed:
    """What one `install` command leaves: a directory or a file, its mode and owner."""

    path: str
    directory: bool
    mode: int
    owner: str
    group: str


def _installs(commands: list[list[str]]) -> dict[str, Installed]:
    """The `install` commands by destination; each must give -m, -o and -g."""
    out: dict[str, Installed] = {}
    for argv in commands:
        if argv[0] != "install":
            continue
        options: dict[str, str] = {}
        operands: list[str] = []
        words = iter(argv[1:])
        for word in words:
            if word in ("-m", "-o", "-g"):
                options[word] = next(words)
            elif word.startswith("-"):
                options[word] = ""
            else:
                operands.append(word)
        assert {"-m", "-o", "-g"} <= set(options), f"README: install without -m -o -g: {argv}"
        directory = "-d" in options
        for dest in operands if directory else operands[-1:]:
            assert dest.startswith("/"), f"README: give install a full destination: {argv}"
            out[dest] = Installed(dest, directory, int(options["-m"], 8), options["-o"],
                                  options["-g"])
    return out


def _table() -> dict[str, tuple[str, str, int]]:
    """The README's table of installed paths: path -> (owner, group, mode)."""
    rows = re.findall(r"^\| `(/[^`]+)` \| (\w+):(\w+) \| (0[0-7]{3}) \|", README.read_text(),
                      re.MULTILINE)
    return {path: (owner, group, int(mode, 8)) for path, owner, group, mode in rows}


def _unit() -> dict[str, str]:
    """The unit's Key=Value settings (the last one of each key)."""
    settings: dict[str, str] = {}
    for line in UNIT.read_text().splitlines():
        if "=" in line and not line.startswith(("#", "[")):
            key, value = line.split("=", 1)
            settings[key] = value
    return settings


def test_the_readme_creates_no_file_with_a_redirection_or_tee() -> None:
    commands = _readme_commands()
    assert commands
    assert not [c for c in commands if c[0] == "tee"]


def test_the_install_steps_set_the_modes_and_owners_of_the_table() -> None:
    installs = _installs(_readme_commands())
    table = _table()
    assert set(installs) == set(table)
    for path, (owner, group, mode) in table.items():
        done = installs[path]
        assert (done.owner, done.group, done.mode) == (owner, group, mode), path


def test_keys_are_0600_to_the_service_user_and_configs_0640() -> None:
    installs = _installs(_readme_commands())
    unit = _unit()
    user, group = unit["User"], unit["Group"]
    companion = load_config(DEPLOY / "companion.yaml", {})
    argv = shlex.split(unit["ExecStart"])
    config_path, gs_key_path = (argv[argv.index(flag) + 1] for flag in ("--config", "--gs-key"))
    assert companion.signing_key_file is not None and companion.node_key_file is not None
    for key_file in (companion.signing_key_file, companion.node_key_file):
        key = installs[str(key_file)]
        assert (key.mode, key.owner, key.group, key.directory) == (0o600, user, group, False)
    for path in (config_path, gs_key_path):
        config = installs[path]
        assert (config.mode, config.owner, config.group) == (0o640, "root", group), path
    logs = installs[str(companion.log_dir)]
    assert logs.directory and logs.owner == user and logs.mode & 0o007 == 0
    assert unit["ReadWritePaths"].split() == [str(companion.log_dir)]
    for done in installs.values():
        if done.path == UNIT_DEST:
            assert (done.owner, done.mode & 0o022) == ("root", 0), "the unit: root's, not writable"
        elif done.path.startswith("/etc/"):
            assert done.mode & 0o027 == 0, f"{done.path}: {done.mode:04o} (group write, others)"
            assert done.owner == "root" or done.path.endswith(".key"), done.path


def test_the_service_user_is_created_with_its_groups() -> None:
    useradd = next(c for c in _readme_commands() if c[0] == "useradd")
    unit = _unit()
    assert useradd[-1] == unit["User"] == unit["Group"] and "--user-group" in useradd
    groups = useradd[useradd.index("--groups") + 1].split(",")
    assert unit["SupplementaryGroups"].split() == groups == ["dialout"]
    assert "/usr/sbin/nologin" in useradd


def _unit_with_this_checkout() -> str:
    """The unit with ExecStart's program replaced by this checkout's `companion` entry point, so
    that `verify` can check the command it runs exists and is executable."""
    program = Path(sys.executable).parent / "companion"
    if not os.access(program, os.X_OK):
        pytest.skip(f"no companion entry point at {program} (the package is not installed)")
    return UNIT.read_text().replace("/opt/sar/.venv/bin/companion", str(program))


def _systemd_analyze() -> str:
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed here: the unit is not verified")
    return tool


def test_the_unit_passes_systemd_analyze_verify(tmp_path: Path) -> None:
    """`systemd-analyze verify`: the unit's sections and keys are known and their values parse,
    its dependencies (network-online.target, multi-user.target) exist, and the ExecStart
    program is executable. It exits 0 on unknown keys and unparsable values, only warning:
    any line about our unit fails the test."""
    tool = _systemd_analyze()
    unit = tmp_path / UNIT.name
    unit.write_text(_unit_with_this_checkout())
    result = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True,
                            timeout=60, check=False)
    about_ours = [line for line in (result.stdout + result.stderr).splitlines()
                  if UNIT.name in line]
    assert result.returncode == 0 and not about_ours, result.stdout + result.stderr


MAX_EXPOSURE = 3.0
"""`systemd-analyze security`'s exposure (0 safe .. 10 unsafe) the unit must stay below; it is
2.0 with the sandboxing in the unit (9.2 without)."""


def test_the_unit_is_sandboxed(tmp_path: Path) -> None:
    tool = _systemd_analyze()
    unit = tmp_path / UNIT.name
    unit.write_text(_unit_with_this_checkout())
    result = subprocess.run([tool, "security", "--offline=yes", "--no-pager", str(unit)],
                            capture_output=True, text=True, timeout=60, check=False)
    found = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", result.stdout)
    if found is None and "offline" in result.stderr:
        pytest.skip(f"this systemd-analyze has no offline security check: {result.stderr[:200]}")
    assert found is not None, result.stdout + result.stderr
    assert float(found.group(1)) <= MAX_EXPOSURE, result.stdout


def test_the_install_commands_leave_those_modes_whatever_the_umask(tmp_path: Path) -> None:
    """The README's `install` commands run for real, in their order, under umask 000, their
    destinations moved under tmp_path (owners dropped: the test need not run as root); the
    MAVLink key comes in on stdin as in the README's pipe, the ground station's public key and
    the drone's node key from the directory they run in. Only the directories a Debian system
    has exist beforehand, so a directory the steps forget to make fails it."""
    tool = shutil.which("install")
    if tool is None:
        pytest.skip("no install(1) here")
    root = tmp_path / "root"
    for system_dir in ("etc/systemd/system", "var/log"):  # what a Debian system has already
        (root / system_dir).mkdir(parents=True)
    work = tmp_path / "work"  # the repository's deploy/, and the key copied from the laptop
    work.mkdir()
    (work / "deploy").symlink_to(DEPLOY)
    (work / "gs_ed25519.pub").write_text("ab" * 32 + "\n")
    (work / "drone1_x25519.key").write_text("a private key\n")
    key = b"00" * 32 + b"\n"
    for argv in _readme_commands():
        if argv[0] != "install":
            continue
        words, args = iter(argv[1:]), []
        for word in words:
            if word in ("-o", "-g"):
                next(words)
            elif word.startswith("/") and word != "/dev/stdin":
                args.append(str(root / word.lstrip("/")))
            else:
                args.append(word)
        subprocess.run(["sh", "-c", 'umask 000 && exec "$@"', "sh", tool, *args], cwd=work,
                       input=key, check=True, timeout=30)
    for path, (_, _, mode) in _table().items():
        assert (root / path.lstrip("/")).stat().st_mode & 0o7777 == mode, path
    assert (root / "etc/sar/mavlink.key").read_bytes() == key
