"""The plan directory from realistic fixtures: plan.yaml, GeoJSON, QGC .plan files, preview."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shapely.geometry import LineString, Polygon

from groundstation.cli import main
from groundstation.planning.area_input import make_local, read_geojson
from groundstation.planning.planner import PlanOptions, plan_local
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.plan import drone_digest, load_plan, plan_digest

from .helpers import in_interior_length, path_line

DATA = Path(__file__).resolve().parents[2] / "data"
FIXTURES = sorted(DATA.glob("area_*.geojson"))


def _plan_dir(tmp_path: Path, fixture: str, *extra: str) -> Path:
    out = tmp_path / "plan"
    assert main(["plan", "--area", str(DATA / fixture), "--out", str(out), "--quiet", *extra]) == 0
    return out


@pytest.mark.parametrize("fixture", [p.name for p in FIXTURES])
def test_every_fixture_plans_with_full_coverage(fixture: str) -> None:
    local = make_local(read_geojson(DATA / fixture))
    n = len(local.starts) or 5
    result = plan_local(
        local.area, local.no_fly, n, local.origin, PlanOptions(), local.starts or None
    )
    blocked = [*local.no_fly, *(Polygon(h) for h in local.area.interiors)]
    areas = [d.metrics.area_m2 for d in result.drones]
    assert max(areas) / min(areas) <= 1.01
    for d in result.drones:
        assert d.metrics.covered_fraction >= 0.995
        traj = result.plan.drones[d.sysid].trajectory
        assert in_interior_length(path_line(traj), blocked) == 0.0
    assert result.totals.covered_fraction >= 0.995


def test_hillside_plan_directory(tmp_path: Path) -> None:
    out = _plan_dir(tmp_path, "area_hillside_holes.geojson", "--mission-id", "hillside")
    plan = load_plan(out / "plan.yaml")
    # Start points carry "drone" properties: those are the drones planned.
    assert sorted(plan.drones) == [1, 2, 3, 4]
    assert plan_digest(load_plan(out / "plan.yaml")) == plan_digest(plan)
    assert len({drone_digest(plan, s) for s in plan.drones}) == 4
    plane = LocalTangentPlane(plan.origin.to_geopoint())
    geo = json.loads((DATA / "area_hillside_holes.geojson").read_text())
    starts = {
        f["properties"]["drone"]: f["geometry"]["coordinates"]
        for f in geo["features"]
        if f["geometry"]["type"] == "Point"
    }
    for sysid, drone in plan.drones.items():
        assert len(drone.no_fly) == 3  # pond, building block, helipad
        lon, lat = starts[sysid]
        e, n, _ = plane.to_enu(GeoPoint(lat, lon, plan.origin.alt_m))
        assert drone.start_m == pytest.approx((e, n), abs=1e-3)
        (x, y, z, _), _ = drone.trajectory.sample(0.0)
        assert (x, y, z) == pytest.approx((e, n, 20.0), abs=1e-3)

    fc = json.loads((out / "plan.geojson").read_text())
    assert fc["type"] == "FeatureCollection"
    by_kind: dict[str, dict[int, dict[str, object]]] = {}
    for f in fc["features"]:
        by_kind.setdefault(f["properties"]["kind"], {})[f["properties"].get("drone", 0)] = f
    regions, paths = by_kind["region"], by_kind["path"]
    assert sorted(regions) == sorted(paths) == [1, 2, 3, 4]
    assert sorted(by_kind["keep_in"]) == [0]  # one for the swarm, no drone property

    def local_ring(ring: list[list[float]]) -> list[tuple[float, float]]:
        return [plane.to_enu(GeoPoint(lat, lon, plan.origin.alt_m))[:2] for lon, lat in ring]

    for sysid, feat in regions.items():
        rings = feat["geometry"]["coordinates"]  # type: ignore[index]
        assert all(r[0] == r[-1] for r in rings)  # RFC 7946: closed rings
        back = Polygon(local_ring(rings[0]), [local_ring(r) for r in rings[1:]])
        assert back.exterior.is_ccw  # right-hand rule
        region = plan.drones[sysid].region[0].as_shapely()
        assert back.symmetric_difference(region).area < 1e-3 * region.area
        line = LineString(local_ring(paths[sysid]["geometry"]["coordinates"]))  # type: ignore[index]
        blocked = [z.as_shapely() for z in plan.drones[sysid].no_fly]
        assert in_interior_length(line, blocked, margin_m=0.05) == 0.0

    qgc = json.loads((out / "drone_2.plan").read_text())
    assert (qgc["fileType"], qgc["version"], qgc["groundStation"]) == ("Plan", 1, "QGroundControl")
    items = qgc["mission"]["items"]
    assert items[0]["command"] == 22  # MAV_CMD_NAV_TAKEOFF
    assert all(i["command"] == 16 and i["type"] == "SimpleItem" for i in items[1:])
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
    assert all(i["params"][6] == 20.0 and i["frame"] == 3 for i in items)
    lat, lon = items[1]["params"][4:6]
    assert 42.5 < lat < 42.7 and 13.2 < lon < 13.4  # lat, lon order in QGC items
    fences = qgc["geoFence"]["polygons"]
    # The three no-fly zones excluded, the keep-in included.
    assert [f["inclusion"] for f in fences] == [False, False, False, True]
    assert qgc["mission"]["plannedHomePosition"][:2] == pytest.approx(
        [starts[2][1], starts[2][0]], abs=1e-7
    )
    assert (out / "preview.png").read_bytes()[:4] == b"\x89PNG"


def test_progress_is_reported_per_stage() -> None:
    seen: list[tuple[str, int, int]] = []
    local = make_local(read_geojson(DATA / "area_valley_concave.geojson"))
    plan_local(local.area, [], 4, local.origin, PlanOptions(), progress=lambda *a: seen.append(a))
    assert [s for s in seen if s[0] == "partition"][-1] == ("partition", 4, 4)
    assert [s for s in seen if s[0] == "coverage"] == [("coverage", i, 4) for i in range(1, 5)]


def test_sysids_and_starts_from_the_command_line(tmp_path: Path) -> None:
    out = _plan_dir(
        tmp_path,
        "area_paper_600x100.geojson",
        "--sysids",
        "7,8,9",
        "--starts",
        "42.6283,13.2862;42.6283,13.2900;42.6283,13.2938",
    )
    plan = load_plan(out / "plan.yaml")
    assert sorted(plan.drones) == [7, 8, 9]
    # The optimal assignment gives each drone the region in front of it (west, centre, east).
    xs = {s: plan.drones[s].region[0].as_shapely().centroid.x for s in (7, 8, 9)}
    assert xs[7] < xs[8] < xs[9]
    for s in (7, 8, 9):
        assert plan.drones[s].metrics is not None
        assert (
            plan.drones[s].metrics.entry_length_m < 100.0
        )  # 30 m south of the area, to a lane corner
