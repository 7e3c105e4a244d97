"""The plan directory: plan.yaml, plan.geojson, one QGroundControl .plan per drone, preview.png.

Everything is written into a temporary directory beside the target, which is renamed into place
only when every file is complete: a failed run leaves nothing behind.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from shapely.geometry import Polygon

from groundstation.outdirs import PLAN_MARKER, mark, may_replace
from groundstation.planning.planner import PlanResult
from groundstation.planning.timing import simplify
from swarmcore.errors import ConfigError, PlanError
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.plan import Plan, save_plan

logger = logging.getLogger(__name__)

PLAN_FILE = "plan.yaml"
GEOJSON_FILE = "plan.geojson"
PREVIEW_FILE = "preview.png"

# MAVLink enums used in the .plan files.
_MAV_CMD_NAV_WAYPOINT = 16
_MAV_CMD_NAV_TAKEOFF = 22
_MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
_MAV_TYPE_QUADROTOR = 2
_MAV_AUTOPILOT_GENERIC = 0


def qgc_file_name(sysid: int) -> str:
    return f"drone_{sysid}.plan"


def _lonlat(plane: LocalTangentPlane, x_m: float, y_m: float, digits: int = 8) -> list[float]:
    g = plane.to_geodetic(x_m, y_m, 0.0)
    return [round(g.lon_deg, digits), round(g.lat_deg, digits)]


def _ring_lonlat(plane: LocalTangentPlane, coords: Any, ccw: bool) -> list[list[float]]:
    pts = [(float(x), float(y)) for x, y, *_ in coords]
    ring = Polygon(pts).exterior
    if ring.is_ccw != ccw:  # RFC 7946: exteriors counter-clockwise, holes clockwise
        pts.reverse()
    return [_lonlat(plane, x, y) for x, y in pts]


def polygon_lonlat(plane: LocalTangentPlane, poly: Polygon) -> list[list[list[float]]]:
    """GeoJSON Polygon coordinates (closed rings, right-hand rule) of a local polygon."""
    return [
        _ring_lonlat(plane, poly.exterior.coords, True),
        *(_ring_lonlat(plane, h.coords, False) for h in poly.interiors),
    ]


def feature_collection(result: PlanResult, plane: LocalTangentPlane) -> dict[str, Any]:
    """Regions (Polygon) and paths (LineString, transits included), each with a `drone`
    property, the transits sorties add (LineString, `"kind": "sortie_transit"`) and the swarm's
    keep-in (Polygon, `"kind": "keep_in"`), in WGS84."""
    features: list[dict[str, Any]] = []
    for d in result.drones:
        m = d.metrics
        features.append(
            {
                "type": "Feature",
                "properties": {"drone": d.sysid, "kind": "region", "area_m2": m.area_m2},
                "geometry": {"type": "Polygon", "coordinates": polygon_lonlat(plane, d.region)},
            }
        )
    for d in result.drones:
        m = d.metrics
        pts = simplify(d.path or d.coverage.waypoints)
        if len(pts) == 1:
            pts = [pts[0], pts[0]]
        features.append(
            {
                "type": "Feature",
                "properties": {
                    "drone": d.sysid,
                    "kind": "path",
                    "length_m": m.path_length_m,
                    "flight_time_s": m.flight_time_s,
                    "altitude_m": result.plan.parameters.altitude_m,
                },
                "geometry": {
                    "type": "LineString",
                    "coordinates": [_lonlat(plane, x, y) for x, y in pts],
                },
            }
        )
    for sysid, legs in sorted(result.sortie_legs.items()):
        for leg in legs:
            features.append(
                {
                    "type": "Feature",
                    "properties": {"drone": sysid, "kind": "sortie_transit"},
                    "geometry": {
                        "type": "LineString",
                        "coordinates": [_lonlat(plane, x, y) for x, y in leg],
                    },
                }
            )
    if result.keep_in is not None:
        features.append(
            {
                "type": "Feature",
                "properties": {"kind": "keep_in"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": polygon_lonlat(plane, result.keep_in),
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def qgc_plan(result: PlanResult, sysid: int, plane: LocalTangentPlane) -> dict[str, Any]:
    """A QGroundControl .plan (JSON, version 1) with the drone's path as waypoints.

    Items: a takeoff to the patrol altitude at the launch point, then one waypoint per corner of
    the path, transits included (altitude relative to home). The no-fly zones go into the
    geofence as exclusion polygons, the keep-in as the inclusion polygon. The planned home's
    altitude is the plan's ground (above mean sea level).
    """
    d = next(d for d in result.drones if d.sysid == sysid)
    params = result.plan.parameters
    alt_m = params.altitude_m
    home = plane.to_geodetic(d.start[0], d.start[1], 0.0)
    items: list[dict[str, Any]] = []

    def item(command: int, lat: float, lon: float, p1: float = 0.0) -> dict[str, Any]:
        return {
            "type": "SimpleItem",
            "autoContinue": True,
            "command": command,
            "doJumpId": len(items) + 1,
            "frame": _MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [p1, 0, 0, None, round(lat, 8), round(lon, 8), alt_m],
            "Altitude": alt_m,
            "AltitudeMode": 1,
            "AMSLAltAboveTerrain": None,
        }

    items.append(item(_MAV_CMD_NAV_TAKEOFF, home.lat_deg, home.lon_deg))
    for x, y in simplify(d.path or d.coverage.waypoints):
        lon, lat = _lonlat(plane, x, y)
        items.append(item(_MAV_CMD_NAV_WAYPOINT, lat, lon))
    fences = [
        {
            "inclusion": False,
            "version": 1,
            "polygon": [[lat, lon] for lon, lat in polygon_lonlat(plane, p)[0][:-1]],
        }
        for p in result.no_fly
    ]
    if result.keep_in is not None:
        fences.append(
            {
                "inclusion": True,
                "version": 1,
                "polygon": [
                    [lat, lon] for lon, lat in polygon_lonlat(plane, result.keep_in)[0][:-1]
                ],
            }
        )
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": _MAV_AUTOPILOT_GENERIC,
            "vehicleType": _MAV_TYPE_QUADROTOR,
            "cruiseSpeed": params.cruise_speed_m_s,
            "hoverSpeed": params.cruise_speed_m_s,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [round(home.lat_deg, 8), round(home.lon_deg, 8), home.alt_m],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": fences},
        "rallyPoints": {"version": 2, "points": []},
    }


def draw_preview(result: PlanResult, path: Path) -> None:
    """PNG of the partition (one colour per drone), no-fly zones, paths, launch points and the
    keep-in (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    def patch(poly: Polygon, **kw: Any) -> PathPatch:
        verts: list[tuple[float, float]] = []
        codes: list[int] = []
        for ring in (poly.exterior, *poly.interiors):
            pts = [(float(x), float(y)) for x, y, *_ in ring.coords]
            verts.extend(pts)
            codes.append(int(MplPath.MOVETO))
            codes.extend([int(MplPath.LINETO)] * (len(pts) - 2))
            codes.append(int(MplPath.CLOSEPOLY))
        return PathPatch(MplPath(verts, codes), **kw)

    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    cmap = plt.get_cmap("tab20")
    for i, d in enumerate(result.drones):
        colour = cmap(i % 20)
        ax.add_patch(patch(d.region, facecolor=colour, alpha=0.35, edgecolor="black", lw=0.6))
        xs, ys = zip(*(d.path or d.coverage.waypoints), strict=True)
        ax.plot(xs, ys, color=colour, lw=0.9)
        ax.plot([d.start[0]], [d.start[1]], marker="^", color="black", ms=4)
        if len(result.drones) <= 40:
            c = d.region.representative_point()
            ax.annotate(str(d.sysid), (c.x, c.y), ha="center", va="center", fontsize=8)
    for p in result.no_fly:
        ax.add_patch(patch(p, facecolor="none", edgecolor="red", hatch="///", lw=0.8))
    if result.keep_in is not None:
        ax.add_patch(patch(result.keep_in, facecolor="none", edgecolor="grey", ls="--", lw=0.8))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    t = result.totals
    ax.set_title(
        f"{result.plan.mission_id}: {len(result.drones)} drones, {t.area_m2 / 1e6:.3f} km², "
        f"{result.plan.parameters.altitude_m:g} m"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_plan_directory(
    result: PlanResult, plane: LocalTangentPlane, out_dir: str | Path, force: bool = False
) -> Path:
    """Write every output into `out_dir` (created), atomically; a non-empty `out_dir` is
    replaced only with `force` and only if this program made it (`groundstation.outdirs`)."""
    out = Path(out_dir)
    try:
        may_replace(out, PLAN_MARKER, force, "groundstation plan")
    except ConfigError as exc:
        raise PlanError(str(exc)) from None
    parent = out.resolve().parent
    if not parent.is_dir():
        raise PlanError("the output directory's parent does not exist", str(parent))
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    try:
        _write_all(result, plane, tmp)
        if out.is_dir():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=parent))
            os.rmdir(old)
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("plan %s written to %s", result.plan.mission_id, out)
    return out


def _write_all(result: PlanResult, plane: LocalTangentPlane, tmp: Path) -> None:
    plan: Plan = result.plan
    save_plan(plan, tmp / PLAN_FILE)
    mark(tmp, PLAN_MARKER, "groundstation plan")
    (tmp / GEOJSON_FILE).write_text(json.dumps(feature_collection(result, plane)), "utf-8")
    for d in result.drones:
        (tmp / qgc_file_name(d.sysid)).write_text(
            json.dumps(qgc_plan(result, d.sysid, plane), indent=1), "utf-8"
        )
    draw_preview(result, tmp / PREVIEW_FILE)
