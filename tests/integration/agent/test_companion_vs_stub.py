"""One companion against one stub vehicle, both real processes over real MAVLink sockets on
loopback, at a real site's elevation (the plan's ground and the home 950 m above sea level): the
planned patrol flown end to end at 20 m above the ground, the link cut and restored, the
companion killed in flight, a vehicle that never becomes ready, homes that do not fit the plan."""

from __future__ import annotations

import math
import signal
import statistics
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.support.flight import Swarm, solo_swarms
from tests.support.plans import make_plan

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

SPEEDUP = 5.0
ALT_M = 20.0


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 120 m x 60 m field for one drone, launched 15 m south of its corner; ground 950 m."""
    work = tmp_path_factory.mktemp("plan")
    make_plan(work, launch_m=[(10.0, -15.0)], mission_id="solo")
    return work / "plan"


@pytest.fixture
def solo(tmp_path: Path, plan_dir: Path) -> Iterator[Callable[..., Swarm]]:
    with solo_swarms(tmp_path, plan_dir, SPEEDUP) as make:
        yield make


def _speed(record: dict[str, Any]) -> float:
    return math.sqrt(sum(record[k] ** 2 for k in ("vn_m_s", "ve_m_s", "vd_m_s")))


def patrol_heights_m(swarm: Swarm) -> list[float]:
    """The vehicle's own height above its home (truth: -down_m) while the companion patrolled."""
    ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
    spans = [r["wall_s"] for r in ticks if r["phase"] == "patrol"]
    assert spans, "never patrolled"
    start, end = min(spans) + 5.0 / SPEEDUP, max(spans)  # after the climb's last metre
    return [-r["down_m"] for r in swarm.truth(1) if start <= r["wall_s"] <= end]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_flies_its_planned_patrol_at_20_m_above_the_ground_returns_and_lands(
    solo: Callable[..., Swarm], autopilot: str
) -> None:
    swarm = solo(autopilot)
    swarm.start_stubs()
    swarm.start_companions()
    assert swarm.companion_exit(1) == 0
    assert swarm.phases(1) == ["takeoff", "patrol", "return", "land", "landed"]
    heights = patrol_heights_m(swarm)
    assert statistics.median(heights) == pytest.approx(ALT_M, abs=0.5)
    assert min(heights) > ALT_M - 1.0 and max(heights) < ALT_M + 1.0
    truth = swarm.truth(1)
    assert max(r["alt_m"] for r in truth) == pytest.approx(950.0 + ALT_M, abs=1.5)  # AMSL
    last = truth[-1]
    assert last["landed"] and not last["armed"]
    assert math.hypot(last["north_m"], last["east_m"]) < 3.0  # back home (its own origin)
    ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick" and r["pose"]]
    xs = [r["pose"][0] for r in ticks if r["phase"] == "patrol"]
    assert min(xs) < 25.0 and max(xs) > 95.0  # the lanes spanned the field
    (datum,) = swarm.events(1, "datum")
    assert "950.0 m above sea level" in datum["detail"]


def test_vehicle_link_cut_mid_flight_and_restored(solo: Callable[..., Swarm]) -> None:
    swarm = solo("px4")
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    stub = swarm.group.children["stub1"].process
    stub.send_signal(signal.SIGSTOP)  # the vehicle goes silent
    try:
        swarm.wait_until("link lost", lambda: swarm.phase(1) == "link_lost", timeout_s=30.0)
    finally:
        stub.send_signal(signal.SIGCONT)
    assert swarm.companion_exit(1) == 0
    phases = swarm.phases(1)
    assert "link_lost" in phases
    after = phases[phases.index("link_lost") + 1 :]
    assert after[0] in ("patrol", "return") and after[-1] == "landed"
    assert swarm.truth(1)[-1]["landed"]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_companion_killed_in_flight_the_vehicle_fails_safe(
    solo: Callable[..., Swarm], autopilot: str
) -> None:
    swarm = solo(autopilot, deploy_params=False)  # the autopilots' own defaults
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    time.sleep(1.0)
    swarm.group.kill("companion1")
    time.sleep(8.0 / SPEEDUP + 1.0)  # past COM_OF_LOSS_T (1 s) / GUID_TIMEOUT (3 s)
    last = swarm.truth(1)[-1]
    assert last["armed"] and not last["landed"] and -last["down_m"] > 5.0
    if autopilot == "px4":
        # PX4 with default parameters and no RC: offboard loss -> AUTO.RTL (docs/stub.md)
        assert last["mode"] == "AUTO.RTL"
    else:
        # ArduCopter: GUID_TIMEOUT zeroes the velocity target; the mode stays GUIDED
        assert last["mode"] == "GUIDED" and _speed(last) < 0.3


def test_a_vehicle_that_never_gets_ready_is_never_armed(solo: Callable[..., Swarm]) -> None:
    swarm = solo("px4")
    swarm.start_stubs("--ready-after-s", "100000")
    swarm.start_companions()
    swarm.wait_until(
        "the companion saying why it waits",
        lambda: "waiting for the vehicle: not ready" in swarm.companion_output(1),
        timeout_s=60.0,
    )
    assert not any(r["armed"] for r in swarm.truth(1))
    assert swarm.phase(1) == "wait"
    swarm.group.children["companion1"].process.send_signal(signal.SIGTERM)
    assert swarm.companion_exit(1, 30.0) == 1  # ended without landing a mission


@pytest.mark.parametrize(
    ("drone", "words"),
    [
        ({"home_up_m": 488.0 - 950.0}, "below the plan's ground"),  # PX4 SITL's default home
        ({"home_xy_m": (400.0, 300.0)}, "outside the area and its launch corridors"),
    ],
)
def test_a_home_that_does_not_fit_the_plan_is_refused_in_one_line(
    solo: Callable[..., Swarm], drone: dict[str, Any], words: str
) -> None:
    swarm = solo("ardupilot", **drone)
    swarm.start_stubs()
    swarm.start_companions()
    assert swarm.companion_exit(1, 90.0) == 2
    refusals = [
        line for line in swarm.companion_output(1).splitlines()
        if line.startswith("companion: refusing to fly:")
    ]
    assert len(refusals) == 1 and words in refusals[0]
    assert not any(r["armed"] for r in swarm.truth(1))
    assert "landed" not in swarm.phases(1)
