"""A launch site 300 m outside the area, as a search team's road or clearing: the drone transits
to its region along the planned corridor, patrols it all, flies back and lands where it took
off. Coverage is measured by the report's own function on the flown poses."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from groundstation.runlogs import RunLogs, coverage
from tests.support.flight import Drone, Swarm
from tests.support.plans import make_plan

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]


def test_launch_300_m_outside_the_area_transit_patrol_return_land(tmp_path: Path) -> None:
    """(PX4 personality; the paper's mission with both is `groundstation simulate
    --launch-distance 300 [--autopilot ardupilot]`, docs/operations.md.)"""
    plan = make_plan(tmp_path, launch_m=[(60.0, -300.0)], mission_id="far")
    assert not plan.in_keep_in(60.0, -400.0) and plan.in_keep_in(60.0, -300.0)
    swarm = Swarm(tmp_path, tmp_path / "plan", [Drone(1, "px4")], speedup=5.0)
    try:
        swarm.start_stubs()
        swarm.start_companions()
        assert swarm.companion_exit(1, 240.0) == 0
    finally:
        swarm.group.stop_all()
    assert swarm.phases(1) == ["takeoff", "patrol", "return", "land", "landed"]
    assert not swarm.events(1, "control")[1:], "control changed hands during the flight"
    last = swarm.truth(1)[-1]
    assert last["landed"] and not last["armed"]
    assert math.hypot(last["north_m"], last["east_m"]) < 3.0  # back at the launch point
    covered, by_region = coverage(RunLogs(tmp_path))
    assert covered >= 0.995 and by_region["1"] >= 0.995
