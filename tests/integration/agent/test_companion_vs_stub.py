"""One companion against one stub vehicle, both real processes over real MAVLink sockets on
loopback, with nothing else running (issue 5): the planned patrol flown end to end, the link cut
and restored, the companion killed in flight, a vehicle that never becomes ready."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from groundstation.processes import ProcessGroup, free_port
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.plan import load_plan

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

ORIGIN = GeoPoint(42.6285498, 13.2863428, 0.0)
SPEEDUP = 5.0


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 120 m x 60 m field for one drone, its start point 15 m south of the corner."""
    work = tmp_path_factory.mktemp("plan")
    plane = LocalTangentPlane(ORIGIN)

    def lonlat(x_m: float, y_m: float) -> list[float]:
        p = plane.to_geodetic(x_m, y_m, 0.0)
        return [round(p.lon_deg, 8), round(p.lat_deg, 8)]

    ring = [lonlat(x, y) for x, y in ((0, 0), (120, 0), (120, 60), (0, 60), (0, 0))]
    area = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [ring]},
            },
            {
                "type": "Feature",
                "properties": {"drone": 1},
                "geometry": {"type": "Point", "coordinates": lonlat(10.0, -15.0)},
            },
        ],
    }
    (work / "area.geojson").write_text(json.dumps(area))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli",
            "plan",
            "--area",
            str(work / "area.geojson"),
            "--drones",
            "1",
            "--out",
            str(work / "plan"),
            "--mission-id",
            "solo",
            "--quiet",
            "--origin",
            f"{ORIGIN.lat_deg},{ORIGIN.lon_deg}",
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return work / "plan"


class Flight:
    """A stub vehicle and a companion as processes; stopped when the test ends."""

    def __init__(self, tmp_path: Path, plan_dir: Path, autopilot: str) -> None:
        self.logs = tmp_path / "logs"
        self.logs.mkdir()
        self.group = ProcessGroup(self.logs)
        plan = load_plan(plan_dir / "plan.yaml")
        start = plan.drone(1).start_m
        self.home = (start[0], start[1])
        home = LocalTangentPlane(ORIGIN).to_geodetic(start[0], start[1], 0.0)
        self.stub_args = [
            "--sysid",
            "1",
            "--autopilot",
            autopilot,
            "--speedup",
            str(SPEEDUP),
            "--home",
            f"{home.lat_deg},{home.lon_deg},0",
            "--truth-log",
            str(self.logs / "truth1.jsonl"),
        ]
        if autopilot == "px4":
            port = free_port()
            self.stub_link, self.companion_link = (
                f"udpout:127.0.0.1:{port}",
                f"udpin:127.0.0.1:{port}",
            )
        else:
            port = free_port(socket.SOCK_STREAM)
            self.stub_link, self.companion_link = f"tcpin:127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"
        self.plan_dir = plan_dir

    def start_stub(self, *extra: str) -> None:
        self.group.start(
            "stub1",
            [
                sys.executable,
                "-m",
                "sim_vehicle_stub",
                "--link",
                self.stub_link,
                *self.stub_args,
                *extra,
            ],
        )

    def start_companion(self, *extra: str) -> None:
        self.group.start(
            "companion1",
            [
                sys.executable,
                "-m",
                "companion.cli",
                "--sysid",
                "1",
                "--link",
                self.companion_link,
                "--plan",
                str(self.plan_dir),
                "--log-dir",
                str(self.logs),
                *extra,
            ],
        )

    def records(self, name: str) -> list[dict[str, Any]]:
        path = self.logs / name
        if not path.exists():
            return []
        out = []
        for line in path.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):  # a line being written
                out.append(json.loads(line))
        return out

    def truth(self) -> list[dict[str, Any]]:
        return self.records("truth1.jsonl")

    def phase(self) -> str | None:
        ticks = [r for r in self.records("drone1.jsonl") if r.get("kind") == "tick"]
        return ticks[-1]["phase"] if ticks else None

    def phases(self) -> list[str]:
        return [
            r["detail"]
            for r in self.records("drone1.jsonl")
            if r.get("kind") == "event" and r.get("what") == "phase_change"
        ]

    def wait_until(self, what: str, condition: Callable[[], bool], timeout_s: float = 90.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return
            if not self.group.children["stub1"].running:
                pytest.fail(f"the stub vehicle exited while waiting for {what}")
            time.sleep(0.2)
        pytest.fail(f"timed out waiting for {what}")

    def companion_exit(self, timeout_s: float = 150.0) -> int:
        process = self.group.children["companion1"].process
        return process.wait(timeout=timeout_s)


@pytest.fixture
def flight_factory(tmp_path: Path, plan_dir: Path) -> Iterator[Callable[[str], Flight]]:
    flights: list[Flight] = []

    def make(autopilot: str) -> Flight:
        flight = Flight(tmp_path, plan_dir, autopilot)
        flights.append(flight)
        return flight

    yield make
    for flight in flights:
        flight.group.stop_all()


def _speed(record: dict[str, Any]) -> float:
    return math.sqrt(sum(record[k] ** 2 for k in ("vn_m_s", "ve_m_s", "vd_m_s")))


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_flies_its_planned_patrol_returns_and_lands(
    flight_factory: Callable[[str], Flight], autopilot: str
) -> None:
    flight = flight_factory(autopilot)
    flight.start_stub()
    flight.start_companion()
    assert flight.companion_exit() == 0
    assert flight.phases() == ["takeoff", "patrol", "return", "land", "landed"]
    truth = flight.truth()
    assert max(-r["down_m"] for r in truth) == pytest.approx(20.0, abs=1.5)
    last = truth[-1]
    assert last["landed"] and not last["armed"]
    assert math.hypot(last["north_m"], last["east_m"]) < 3.0  # back home (its own origin)
    ticks = [r for r in flight.records("drone1.jsonl") if r.get("kind") == "tick" and r["pose"]]
    xs = [r["pose"][0] for r in ticks if r["phase"] == "patrol"]
    assert min(xs) < 25.0 and max(xs) > 95.0  # the lanes spanned the field


def test_vehicle_link_cut_mid_flight_and_restored(flight_factory: Callable[[str], Flight]) -> None:
    flight = flight_factory("px4")
    flight.start_stub()
    flight.start_companion()
    flight.wait_until("patrol", lambda: flight.phase() == "patrol")
    stub = flight.group.children["stub1"].process
    stub.send_signal(signal.SIGSTOP)  # the vehicle goes silent
    try:
        flight.wait_until("link lost", lambda: flight.phase() == "link_lost", timeout_s=30.0)
    finally:
        stub.send_signal(signal.SIGCONT)
    assert flight.companion_exit() == 0
    phases = flight.phases()
    assert "link_lost" in phases
    after = phases[phases.index("link_lost") + 1 :]
    assert after[0] in ("patrol", "return") and after[-1] == "landed"
    assert flight.truth()[-1]["landed"]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_companion_killed_in_flight_the_vehicle_fails_safe(
    flight_factory: Callable[[str], Flight], autopilot: str
) -> None:
    flight = flight_factory(autopilot)
    flight.start_stub()
    flight.start_companion()
    flight.wait_until("patrol", lambda: flight.phase() == "patrol")
    time.sleep(1.0)
    flight.group.kill("companion1")
    time.sleep(8.0 / SPEEDUP + 1.0)  # past COM_OF_LOSS_T (1 s) / GUID_TIMEOUT (3 s)
    last = flight.truth()[-1]
    assert last["armed"] and not last["landed"] and -last["down_m"] > 5.0
    if autopilot == "px4":
        # PX4 with default parameters and no RC: offboard loss -> AUTO.RTL (docs/stub.md)
        assert last["mode"] == "AUTO.RTL"
    else:
        # ArduCopter: GUID_TIMEOUT zeroes the velocity target; the mode stays GUIDED
        assert last["mode"] == "GUIDED" and _speed(last) < 0.3


def test_a_vehicle_that_never_gets_ready_is_never_armed(
    flight_factory: Callable[[str], Flight],
) -> None:
    flight = flight_factory("px4")
    flight.start_stub("--ready-after-s", "100000")
    flight.start_companion()
    log = flight.logs / "companion1.log"
    flight.wait_until(
        "the companion saying why it waits",
        lambda: log.exists() and "waiting for the vehicle: not ready" in log.read_text(),
        timeout_s=60.0,
    )
    assert not any(r["armed"] for r in flight.truth())
    assert flight.phase() == "wait"
    flight.group.children["companion1"].process.send_signal(signal.SIGTERM)
    assert flight.companion_exit(30.0) == 1  # ended without landing a mission
