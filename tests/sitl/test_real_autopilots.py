"""The companion against a REAL autopilot's software-in-the-loop build, when one is on this
machine: ArduCopter SITL (`ARDUPILOT_SITL_BIN` = build/sitl/bin/arducopter) and PX4 SITL with
its SIH quadrotor (`PX4_SITL_BIN` = build/px4_sitl_default/bin/px4). None is shipped or built by
this project; without the variable each test is skipped with the reason. The site is the
paper's, 950 m above sea level, as a real home reports it.

    ARDUPILOT_SITL_BIN=$HOME/ardupilot/build/sitl/bin/arducopter \
    ARDUPILOT_SITL_DEFAULTS=$HOME/ardupilot/Tools/autotest/default_params/copter.parm \
        scripts/test.sh tests/sitl -m sitl
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundstation.processes import Child, ProcessGroup
from swarmcore.plan import load_plan
from tests.support.flight import read_jsonl, wait_until
from tests.support.keys import node_key_args
from tests.support.plans import ORIGIN, SITE_GROUND_ALT_M, make_plan

pytestmark = [pytest.mark.sitl, pytest.mark.integration, pytest.mark.slow,
              pytest.mark.timeout(900)]

SPEEDUP = 5
ALT_M = 20.0


def _binary(variable: str, what: str) -> Path:
    value = os.environ.get(variable)
    if not value:
        pytest.skip(f"no {what}: set {variable} to run this test against it")
    path = Path(value)
    if not (path.is_file() and os.access(path, os.X_OK)):
        pytest.fail(f"{variable}={value} is not an executable file")
    return path


@pytest.fixture
def group(tmp_path: Path) -> Iterator[ProcessGroup]:
    logs = tmp_path / "logs"
    logs.mkdir()
    with ProcessGroup(logs) as g:
        yield g


def _patrol_heights_m(logs: Path) -> list[float]:
    """relative_alt (the autopilot's own height above home) while the companion patrolled."""
    from pymavlink import mavutil

    ticks = [r for r in read_jsonl(logs / "drone1.jsonl") if r.get("kind") == "tick"]
    patrol = [r["wall_s"] for r in ticks if r["phase"] == "patrol"]
    assert patrol, "the companion never patrolled"
    start, end = min(patrol) + 10.0 / SPEEDUP, max(patrol)
    log = mavutil.mavlink_connection(str(logs / "drone1.tlog"), dialect="all")
    heights = []
    while (msg := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        if start <= getattr(msg, "_timestamp", 0.0) <= end:
            heights.append(msg.relative_alt / 1000.0)
    return heights


def _fly(group: ProcessGroup, plan_dir: Path, link: str) -> None:
    logs = group.log_dir
    group.start("companion1", [sys.executable, "-m", "companion.cli", "--sysid", "1",
                               "--link", link, "--plan", str(plan_dir), "--log-dir", str(logs),
                               *node_key_args(plan_dir.parent, 1)])
    process = group.children["companion1"].process
    assert process.wait(timeout=800) == 0, (logs / "companion1.log").read_text()[-3000:]
    heights = _patrol_heights_m(logs)
    assert statistics.median(heights) == pytest.approx(ALT_M, abs=1.0)


def test_arducopter_sitl_flies_the_plan_20_m_above_a_950_m_site(
    tmp_path: Path, group: ProcessGroup
) -> None:
    binary = _binary("ARDUPILOT_SITL_BIN", "ArduCopter SITL binary")
    defaults = os.environ.get("ARDUPILOT_SITL_DEFAULTS") or str(
        binary.parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
    )
    plan = make_plan(tmp_path / "work", launch_m=[(10.0, -15.0)], mission_id="sitl")
    x_m, y_m = plan.drone(1).start_m
    from swarmcore.geodesy import GeoPoint, LocalTangentPlane

    home = LocalTangentPlane(GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, SITE_GROUND_ALT_M))
    h = home.to_geodetic(x_m, y_m, 0.0)
    instance = next(i for i in range(1, 50) if _tcp_free(5760 + 10 * i))
    run = tmp_path / "sitl"
    run.mkdir()
    _start_in(group, run, "sitl", [
        str(binary), "--model", "+", "--speedup", str(SPEEDUP), "--defaults", defaults,
        f"-I{instance}", "--home", f"{h.lat_deg:.8f},{h.lon_deg:.8f},{h.alt_m:.2f},0",
    ])
    port = 5760 + 10 * instance
    wait_until("the SITL's MAVLink port", lambda: not _tcp_free(port), 60.0)
    _fly(group, tmp_path / "work" / "plan", f"tcp:127.0.0.1:{port}")
    assert load_plan(tmp_path / "work" / "plan" / "plan.yaml").origin.alt_m == SITE_GROUND_ALT_M


def test_px4_sitl_sih_flies_the_plan_20_m_above_a_950_m_site(
    tmp_path: Path, group: ProcessGroup
) -> None:
    binary = _binary("PX4_SITL_BIN", "PX4 SITL binary")
    plan = make_plan(tmp_path / "work", launch_m=[(10.0, -15.0)], mission_id="sitl")
    x_m, y_m = plan.drone(1).start_m
    from swarmcore.geodesy import GeoPoint, LocalTangentPlane

    home = LocalTangentPlane(GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, SITE_GROUND_ALT_M))
    h = home.to_geodetic(x_m, y_m, 0.0)
    run = tmp_path / "px4"
    run.mkdir()
    if not _udp_free(14540):
        pytest.skip("udp port 14540 (PX4 SITL's onboard link) is in use")
    _start_in(group, run, "sitl", [str(binary), "-d", str(binary.parents[1] / "etc")], env={
        "PX4_SYS_AUTOSTART": "10040", "PX4_SIM_MODEL": "sihsim_quadx",
        "PX4_SIM_SPEED_FACTOR": str(SPEEDUP), "HEADLESS": "1",
        "PX4_HOME_LAT": f"{h.lat_deg:.8f}", "PX4_HOME_LON": f"{h.lon_deg:.8f}",
        "PX4_HOME_ALT": f"{h.alt_m:.2f}",
    })
    _fly(group, tmp_path / "work" / "plan", "udpin:127.0.0.1:14540")


def _start_in(group: ProcessGroup, cwd: Path, name: str, argv: list[str],
              env: dict[str, str] | None = None) -> None:
    """Start a SITL in its own working folder (it writes its eeprom / parameters there), its
    output in the group's logs, stopped with the group."""
    log = (group.log_dir / f"{name}.log").open("ab")
    process = subprocess.Popen(argv, cwd=cwd, stdout=log, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL, env={**os.environ, **(env or {})})
    group.children[name] = Child(name, argv, process, group.log_dir / f"{name}.log", log)


def _tcp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        return s.connect_ex(("127.0.0.1", port)) != 0


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True

