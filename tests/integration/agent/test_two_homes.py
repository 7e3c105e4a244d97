"""Two drones launched from homes 15 m apart in elevation (as on a hillside): each flies the plan's
20 m above its own launch point, the swarm compares heights in one datum, and neither refuses."""

from __future__ import annotations

import re
import statistics
from pathlib import Path

import pytest

from tests.support.flight import Drone, Swarm
from tests.support.plans import SITE_GROUND_ALT_M, make_plan

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]

ALT_M = 20.0
SPEEDUP = 5.0


def test_two_drones_from_homes_15_m_apart_each_patrol_20_m_above_their_own_ground(
    tmp_path: Path,
) -> None:
    make_plan(tmp_path / "work", drones=2, launch_m=[(20.0, -15.0), (140.0, -15.0)],
              width_m=160.0, height_m=60.0, mission_id="hill")
    swarm = Swarm(tmp_path, tmp_path / "work" / "plan",
                  [Drone(1, "px4", home_up_m=0.0), Drone(2, "ardupilot", home_up_m=15.0)],
                  speedup=SPEEDUP)
    try:
        swarm.start_stubs()
        swarm.start_companions()
        assert swarm.companion_exit(1, 200.0) == 0
        assert swarm.companion_exit(2, 200.0) == 0
    finally:
        swarm.group.stop_all()
    for sysid, home_up_m in ((1, 0.0), (2, 15.0)):
        ticks = [r for r in swarm.flight_log(sysid) if r.get("kind") == "tick"]
        patrol = [r["wall_s"] for r in ticks if r["phase"] == "patrol"]
        start, end = min(patrol) + 5.0 / SPEEDUP, max(patrol)
        truth = [r for r in swarm.truth(sysid) if start <= r["wall_s"] <= end]
        above_home = [-r["down_m"] for r in truth]
        assert statistics.median(above_home) == pytest.approx(ALT_M, abs=0.5)
        assert min(above_home) > ALT_M - 1.0 and max(above_home) < ALT_M + 1.0
        above_sea = statistics.median(r["alt_m"] for r in truth)
        assert above_sea == pytest.approx(SITE_GROUND_ALT_M + home_up_m + ALT_M, abs=1.0)
        # the mission frame's z (what teammates compare) is the height above the plan's ground
        zs = [r["pose"][2] for r in ticks if r["phase"] == "patrol" and r["pose"]]
        assert statistics.median(zs) == pytest.approx(home_up_m + ALT_M, abs=1.0)
        (datum,) = swarm.events(sysid, "datum")
        found = re.search(r"z = ([-+]\d+\.\d) m", datum["detail"])
        assert found and float(found.group(1)) == pytest.approx(home_up_m, abs=0.1)
