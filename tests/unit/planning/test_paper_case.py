"""The paper's case: a 600 m x 100 m area, three drones, 20 m, 90 deg nadir camera."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest
from shapely.geometry import box

from groundstation.cli import main
from groundstation.planning.planner import PlanOptions, plan_local
from swarmcore.geodesy import GeoPoint
from swarmcore.plan import load_plan

from .helpers import max_step_speed, sampled_footprint

DATA = Path(__file__).resolve().parents[2] / "data"


def test_three_regions_of_200_by_100_m() -> None:
    t0 = time.perf_counter()
    result = plan_local(box(0.0, 0.0, 600.0, 100.0), [], 3, GeoPoint(42.6, 13.3), PlanOptions())
    elapsed = time.perf_counter() - t0
    assert elapsed < 1.0
    bounds = sorted(tuple(round(v, 6) for v in d.region.bounds) for d in result.drones)
    assert bounds == [(0, 0, 200, 100), (200, 0, 400, 100), (400, 0, 600, 100)]
    for d in result.drones:
        assert d.region.area == pytest.approx(20_000.0, rel=1e-9)
    params = result.plan.parameters
    assert (params.altitude_m, params.camera_fov_deg) == (20.0, 90.0)
    assert params.swath_m == pytest.approx(40.0)  # 2 * 20 m * tan(45 deg)
    assert params.lane_spacing_m == pytest.approx(32.0)  # 20 % side overlap
    assert (params.orbit_rate_deg_s, params.sigma_ca_m) == (5.0, 10.0)
    # Without start points the drones are given the regions west to east.
    assert [d.region.bounds[0] for d in result.drones] == pytest.approx([0.0, 200.0, 400.0])


def test_paper_case_paths_cover_their_regions_at_altitude_facing_travel() -> None:
    result = plan_local(box(0.0, 0.0, 600.0, 100.0), [], 3, GeoPoint(42.6, 13.3), PlanOptions())
    for d in result.drones:
        traj = result.plan.drones[d.sysid].trajectory
        assert {k[3] for k in traj.knots} == {20.0}
        # Three lanes along the 200 m side (the sweep that needs the fewest turns), 30 m apart.
        assert len(d.coverage.lanes) == 3
        covered = sampled_footprint(traj, 40.0, 40.0, 1.0)
        assert d.region.intersection(covered).area / d.region.area >= 0.999
        assert d.metrics.covered_fraction >= 0.995
        step, rate = max_step_speed(traj, 0.05)
        assert rate <= 5.0 + 1e-9 and step <= 5.0 + 1e-6
        for t in range(0, int(traj.end_time_s)):
            (_, _, _, psi), (vx, vy, _, _) = traj.sample(t + 0.5)
            if math.hypot(vx, vy) > 0.1:  # camera faces the direction of travel
                assert abs(math.remainder(psi - math.atan2(vy, vx), 2 * math.pi)) < 1e-6
        assert d.metrics.path_ratio <= 1.15


def test_paper_case_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plan"
    code = main(
        [
            "plan",
            "--area",
            str(DATA / "area_paper_600x100.geojson"),
            "--drones",
            "3",
            "--altitude",
            "20",
            "--out",
            str(out),
            "--mission-id",
            "paper",
        ]
    )
    assert code == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        ".sar-swarm-plan",  # the planner's mark: --force may replace this directory, nothing else
        "drone_1.plan",
        "drone_2.plan",
        "drone_3.plan",
        "plan.geojson",
        "plan.yaml",
        "preview.png",
    ]
    plan = load_plan(out / "plan.yaml")
    assert plan.mission_id == "paper" and sorted(plan.drones) == [1, 2, 3]
    for drone in plan.drones.values():
        region = drone.region[0].as_shapely()
        minx, miny, maxx, maxy = region.bounds
        assert maxx - minx == pytest.approx(200.0, abs=0.5)
        assert maxy - miny == pytest.approx(100.0, abs=0.5)
        assert region.area == pytest.approx(20_000.0, rel=2e-3)
    table = capsys.readouterr().out
    assert "drone" in table and "covered" in table and "all" in table
    assert (out / "preview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fc = json.loads((out / "plan.geojson").read_text())
    assert fc["type"] == "FeatureCollection"
    kinds = sorted(
        (f["properties"].get("drone", 0), f["properties"]["kind"], f["geometry"]["type"])
        for f in fc["features"]
    )
    assert kinds == [(0, "keep_in", "Polygon")] + [
        (s, k, t) for s in (1, 2, 3) for k, t in (("path", "LineString"), ("region", "Polygon"))
    ]
