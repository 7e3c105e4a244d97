"""Never fight the pilot (companion.ownership against real stub processes): the companion's own
stall is retaken, a bounded number of times; after a link outage that found the vehicle in RTL,
it stays in RTL; a mode change from a ground station is never overridden."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.support.flight import Drone, Swarm
from tests.support.plans import make_plan

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

SPEEDUP = 5.0


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A field large enough for a minute of patrol (300 m x 120 m, one drone)."""
    work = tmp_path_factory.mktemp("plan")
    make_plan(work, launch_m=[(10.0, -15.0)], width_m=300.0, height_m=120.0, mission_id="pilot")
    return work / "plan"


@pytest.fixture
def solo(tmp_path: Path, plan_dir: Path) -> Iterator[Callable[..., Swarm]]:
    swarms: list[Swarm] = []

    def make(autopilot: str, **drone: Any) -> Swarm:
        swarm = Swarm(tmp_path, plan_dir, [Drone(1, autopilot, **drone)], speedup=SPEEDUP)
        swarms.append(swarm)
        return swarm

    yield make
    for swarm in swarms:
        swarm.group.stop_all()


def control_events(swarm: Swarm) -> list[str]:
    return [str(e["detail"]) for e in swarm.events(1, "control")]


def modes_after(swarm: Swarm, wall_s: float) -> list[str]:
    return [r["mode"] for r in swarm.truth(1) if r["wall_s"] > wall_s]


def test_our_own_stall_is_retaken_a_bounded_number_of_times(solo: Callable[..., Swarm]) -> None:
    """PX4 with COM_OBL_RC_ACT = Hold (deploy/px4-params.txt): each freeze of the companion
    (2.5 s of vehicle time without setpoints) makes the vehicle hold; the companion takes it
    back, at most 3 times a minute (vehicle time), then leaves it holding."""
    swarm = solo("px4")  # deploy/'s parameters: COM_OBL_RC_ACT = Hold
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    companion = swarm.group.children["companion1"].process
    for _ in range(5):  # five stalls within 60 s of vehicle time (12 s of wall time)
        companion.send_signal(signal.SIGSTOP)
        time.sleep(2.5 / SPEEDUP)
        companion.send_signal(signal.SIGCONT)
        time.sleep(7.0 / SPEEDUP)
    time.sleep(5.0 / SPEEDUP)
    events = control_events(swarm)
    retakes = [e for e in events if e.endswith("taking control (failsafe)")]
    stalls = [e for e in events if e.startswith("failsafe hold after our setpoint stall")]
    assert len(retakes) == 3 and len(stalls) == 4, events  # the 5th finds it still holding
    assert not any(e.startswith("mode") and "not ours" in e for e in events), events
    assert swarm.truth(1)[-1]["mode"] == "AUTO.LOITER"  # the fourth stall's hold is left alone


def test_after_a_link_outage_that_found_it_in_rtl_the_vehicle_stays_in_rtl(
    solo: Callable[..., Swarm],
) -> None:
    """PX4 with its default parameters and no RC: the outage stops the setpoints, the vehicle
    goes AUTO.RTL; once the link is back the companion reads the mode and leaves it alone."""
    swarm = solo("px4", deploy_params=False)
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    stub = swarm.group.children["stub1"].process
    stub.send_signal(signal.SIGSTOP)
    try:
        swarm.wait_until("link lost", lambda: swarm.phase(1) == "link_lost", timeout_s=30.0)
    finally:
        stub.send_signal(signal.SIGCONT)
    back_s = time.time()
    assert swarm.companion_exit(1) == 0
    modes = modes_after(swarm, back_s + 1.0)
    assert modes and "OFFBOARD" not in modes and "AUTO.RTL" in modes
    assert any("mode rtl not ours" in e for e in control_events(swarm))
    assert "taking control (pilot)" not in control_events(swarm)
    assert "landed (pilot had control)" in swarm.companion_output(1)
