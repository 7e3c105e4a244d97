"""Plans made in-process with the real planner, for tests that need one."""

from __future__ import annotations

import json
from pathlib import Path

from groundstation.cli import main as groundstation
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.plan import Plan, load_plan, save_plan
from tests.support.keys import gs_signer, keyed

ORIGIN = GeoPoint(42.6285498, 13.2863428, 0.0)
"""The paper's area (its ground is about 950 m above sea level)."""
SITE_GROUND_ALT_M = 950.0


def lonlat(x_m: float, y_m: float, origin: GeoPoint = ORIGIN) -> list[float]:
    """[lon, lat] (GeoJSON order) of a mission-frame point about `origin`."""
    p = LocalTangentPlane(origin).to_geodetic(x_m, y_m, 0.0)
    return [round(p.lon_deg, 8), round(p.lat_deg, 8)]


def field_geojson(width_m: float = 120.0, height_m: float = 60.0) -> dict[str, object]:
    """A rectangle east and north of the origin."""
    ring = [lonlat(x, y) for x, y in ((0, 0), (width_m, 0), (width_m, height_m), (0, height_m),
                                       (0, 0))]
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {},
             "geometry": {"type": "Polygon", "coordinates": [ring]}},
        ],
    }


def make_plan(
    work: Path,
    *,
    drones: int = 1,
    ground_alt_m: float = SITE_GROUND_ALT_M,
    launch_m: list[tuple[float, float]] | None = None,
    width_m: float = 120.0,
    height_m: float = 60.0,
    mission_id: str = "test",
) -> Plan:
    """Plan a `width_m` x `height_m` field (mission frame about ORIGIN at `ground_alt_m`) for
    `drones` drones launched from `launch_m` (mission-frame x, y; default: the planner's).
    The plan names the ground station key of `work`/keys (`tests.support.keys.gs_signer`), so
    companions flying it obey what that key signs."""
    work.mkdir(parents=True, exist_ok=True)
    area = work / "area.geojson"
    area.write_text(json.dumps(field_geojson(width_m, height_m)))
    args = [
        "plan", "--area", str(area), "--drones", str(drones), "--out", str(work / "plan"),
        "--mission-id", mission_id, "--quiet", "--origin", f"{ORIGIN.lat_deg},{ORIGIN.lon_deg}",
        "--ground-alt-m", str(ground_alt_m),
    ]
    if launch_m is not None:
        points = [LocalTangentPlane(ORIGIN).to_geodetic(x, y, 0.0) for x, y in launch_m]
        args += ["--launch", ";".join(f"{p.lat_deg:.8f},{p.lon_deg:.8f}" for p in points)]
    code = groundstation(args)
    assert code == 0, f"groundstation plan failed ({code})"
    path = work / "plan" / "plan.yaml"
    plan = keyed(load_plan(path), work).model_copy(
        update={"ground_station_key": gs_signer(work).public_key_hex}
    )
    save_plan(plan, path)
    return plan
