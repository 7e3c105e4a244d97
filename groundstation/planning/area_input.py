"""The mission area from GeoJSON (RFC 7946: WGS84 longitude, latitude), checked and made local.

Accepted: a Polygon, a MultiPolygon, a Feature holding one, or a FeatureCollection of them.
- Polygon and MultiPolygon features are the area (their union); their holes are not flown over.
- A feature whose properties have `"no_fly": true` is a no-fly zone: it is taken out of the area
  and never flown over, even in transit.
- Point features are drone launch (start) points; `"drone": <MAVLink system id>` in their
  properties says which drone launches there (otherwise drones 1..N in the order of the points).
- Third coordinates, if every position has one, are heights in metres; `ground_altitude` takes
  their mean as the site's ground elevation above mean sea level.

Every problem is a `PlanError` whose message says what is wrong and whose `feature` says where
(`features[2].geometry.coordinates[0][5]`, a lon/lat for a self-intersection).
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import Polygon

from groundstation.planning.routing import Point
from swarmcore.errors import ConfigError, PlanError
from swarmcore.geodesy import MAX_TANGENT_PLANE_RADIUS_M, GeoPoint, LocalTangentPlane

logger = logging.getLogger(__name__)

NO_FLY_PROPERTY = "no_fly"
DRONE_PROPERTY = "drone"

HEIGHT_SPREAD_WARN_M = 30.0
"""GeoJSON heights that spread over more than this get a warning (one mean stands for a slope)."""
MIN_GROUND_ALT_M, MAX_GROUND_ALT_M = -500.0, 9000.0

LonLat = tuple[float, float]
Ring = list[LonLat]


@dataclass(slots=True)
class GeoArea:
    """The area as read (lon/lat), before it is made local."""

    areas: list[tuple[str, list[Ring]]] = field(default_factory=list)
    """(where, [exterior, hole, ...]) per polygon of the area."""
    no_fly: list[tuple[str, list[Ring]]] = field(default_factory=list)
    starts: list[tuple[str, LonLat, int | None]] = field(default_factory=list)
    positions: int = 0
    """How many positions the file holds (area, no-fly zones and points)."""
    heights_m: list[float] = field(default_factory=list)
    """The third coordinates of those positions that have one."""


@dataclass(frozen=True, slots=True)
class LocalArea:
    """The area in the mission ENU frame about `origin`."""

    origin: GeoPoint
    plane: LocalTangentPlane
    area: Polygon
    """Union of the area polygons (holes included as holes)."""
    no_fly: list[Polygon]
    starts: list[Point]
    start_sysids: list[int | None]
    no_fly_where: list[str] = field(default_factory=list)
    """Where each no-fly polygon comes from in the file (for error messages)."""


def read_geojson(path: str | Path) -> GeoArea:
    """Parse and check a GeoJSON file (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanError(f"cannot read the area file: {exc.strerror or exc}", str(path)) from None
    except UnicodeDecodeError:
        raise PlanError("the area file is not UTF-8 text, so not GeoJSON", str(path)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(
            f"not GeoJSON: invalid JSON ({exc.msg})", f"{path}:{exc.lineno}:{exc.colno}"
        ) from None
    return parse_geojson(data, str(path))


def parse_geojson(data: Any, source: str = "<geojson>") -> GeoArea:
    """Check a decoded GeoJSON object; PlanError naming what and where on any problem."""
    out = GeoArea()
    if not isinstance(data, dict) or not isinstance(data.get("type"), str):
        raise PlanError("not GeoJSON: expected an object with a 'type'", source)
    kind = data["type"]
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise PlanError("FeatureCollection without a 'features' list", source)
        for i, feat in enumerate(features):
            _feature(feat, f"{source}: features[{i}]", out)
    elif kind == "Feature":
        _feature(data, f"{source}: feature", out)
    elif kind in ("Polygon", "MultiPolygon"):
        _geometry(data, f"{source}: geometry", False, out)
    else:
        raise PlanError(
            f"wrong GeoJSON type {kind!r}: expected Polygon, MultiPolygon, Feature or "
            "FeatureCollection",
            source,
        )
    if not out.areas:
        raise PlanError("no area: the GeoJSON holds no Polygon or MultiPolygon to fly over", source)
    _collect_heights(data, source, out)
    return out


def _collect_heights(data: dict[str, Any], source: str, out: GeoArea) -> None:
    """Count the (already checked) positions, each ring's closing one excepted, and keep their
    third coordinates."""
    if data["type"] == "FeatureCollection":
        geoms = [
            (f"{source}: features[{i}]", f["geometry"]) for i, f in enumerate(data["features"])
        ]
    elif data["type"] == "Feature":
        geoms = [(f"{source}: feature", data["geometry"])]
    else:
        geoms = [(f"{source}: geometry", data)]
    for where, geom in geoms:
        coords = geom["coordinates"]
        if geom["type"] == "Point":
            positions = [coords]
        elif geom["type"] == "Polygon":  # a ring's closing position repeats its first
            positions = [p for ring in coords for p in ring[:-1]]
        else:
            positions = [p for poly in coords for ring in poly for p in ring[:-1]]
        for pos in positions:
            out.positions += 1
            if len(pos) >= 3:
                height = float(pos[2])
                if not math.isfinite(height):
                    raise PlanError("a position's height is not finite", where)
                out.heights_m.append(height)


def ground_altitude(geo: GeoArea, given_m: float | None = None) -> tuple[float, list[str]]:
    """The site's ground elevation above mean sea level (the plan's z = 0) and warning lines.

    `given_m` (the command line's) wins; otherwise the mean of the GeoJSON's third coordinates
    if every position has one; otherwise 0 m, with a warning that real sites are not at sea
    level. PlanError for a value no site on Earth has.
    """
    warnings: list[str] = []
    if given_m is not None:
        ground_m = given_m
    elif geo.heights_m and len(geo.heights_m) == geo.positions:
        ground_m = sum(geo.heights_m) / len(geo.heights_m)
        spread_m = max(geo.heights_m) - min(geo.heights_m)
        warnings.append(
            f"note: ground altitude {ground_m:.1f} m above sea level, the mean of the GeoJSON "
            "heights (RFC 7946 says heights above the WGS84 ellipsoid, tens of metres from sea "
            "level in places: if yours are, give --ground-alt-m)"
        )
        if spread_m > HEIGHT_SPREAD_WARN_M:
            warnings.append(
                f"warning: the GeoJSON heights spread over {spread_m:.0f} m "
                f"({min(geo.heights_m):.0f} to {max(geo.heights_m):.0f} m): the plan's ground is "
                "their mean, and a drone launched far above or below it will be refused; give "
                "--ground-alt-m (the launch site's elevation)"
            )
    else:
        partial = (
            f" (only {len(geo.heights_m)} of {geo.positions} GeoJSON positions have a height)"
            if geo.heights_m
            else ""
        )
        ground_m = 0.0
        warnings.append(
            "warning: ground altitude 0 m above sea level: no --ground-alt-m and no heights in "
            f"the GeoJSON{partial}; real sites are not at sea level, and the companion will "
            "refuse a home that disagrees with the plan's ground: give --ground-alt-m"
        )
    if not (math.isfinite(ground_m) and MIN_GROUND_ALT_M <= ground_m <= MAX_GROUND_ALT_M):
        raise PlanError(
            f"ground altitude {ground_m} m is not a site's elevation above sea level "
            f"({MIN_GROUND_ALT_M:g} to {MAX_GROUND_ALT_M:g} m)"
        )
    return ground_m, warnings


def _feature(feat: Any, where: str, out: GeoArea) -> None:
    if not isinstance(feat, dict) or feat.get("type") != "Feature":
        raise PlanError("expected a Feature", where)
    props = feat.get("properties") or {}
    if not isinstance(props, dict):
        raise PlanError("properties must be an object", where)
    no_fly = props.get(NO_FLY_PROPERTY, False)
    if not isinstance(no_fly, bool):
        raise PlanError(f"property {NO_FLY_PROPERTY!r} must be true or false", where)
    geom = feat.get("geometry")
    if not isinstance(geom, dict):
        raise PlanError("feature has no geometry", where)
    if geom.get("type") == "Point":
        if no_fly:
            raise PlanError("a no-fly zone must be a Polygon or MultiPolygon, not a Point", where)
        sysid = props.get(DRONE_PROPERTY)
        if sysid is not None and (
            isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255
        ):
            raise PlanError(
                f"property {DRONE_PROPERTY!r} must be a MAVLink system id 1..255", where
            )
        lon_lat = _position(geom.get("coordinates"), f"{where}.geometry.coordinates")
        out.starts.append((where, lon_lat, sysid))
        return
    _geometry(geom, f"{where}.geometry", no_fly, out)


def _geometry(geom: dict[str, Any], where: str, no_fly: bool, out: GeoArea) -> None:
    kind = geom.get("type")
    coords = geom.get("coordinates")
    target = out.no_fly if no_fly else out.areas
    if kind == "Polygon":
        target.append((where, _polygon(coords, f"{where}.coordinates")))
    elif kind == "MultiPolygon":
        if not isinstance(coords, list) or not coords:
            raise PlanError("MultiPolygon coordinates must be a non-empty list", where)
        for j, poly in enumerate(coords):
            target.append(
                (f"{where}.coordinates[{j}]", _polygon(poly, f"{where}.coordinates[{j}]"))
            )
    else:
        raise PlanError(
            f"wrong geometry type {kind!r}: expected Polygon, MultiPolygon (or Point for a start)",
            where,
        )


def _position(pos: Any, where: str) -> LonLat:
    if (
        not isinstance(pos, list)
        or len(pos) < 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in pos)
    ):
        raise PlanError("a position must be [longitude, latitude] numbers", where)
    lon, lat = float(pos[0]), float(pos[1])
    if not (math.isfinite(lon) and math.isfinite(lat)):
        raise PlanError("a position is not finite", where)
    if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
        if -90.0 <= lon <= 90.0 and -180.0 <= lat <= 180.0:
            raise PlanError(
                f"coordinates look swapped: [{pos[0]}, {pos[1]}] has latitude {lat} out of range; "
                "GeoJSON positions are [longitude, latitude]",
                where,
            )
        raise PlanError(f"position [{pos[0]}, {pos[1]}] is out of the WGS84 range", where)
    return lon, lat


def _polygon(rings: Any, where: str) -> list[Ring]:
    if not isinstance(rings, list) or not rings:
        raise PlanError("Polygon coordinates must be a non-empty list of rings", where)
    out: list[Ring] = []
    for r, ring in enumerate(rings):
        rw = f"{where}[{r}]"
        if not isinstance(ring, list):
            raise PlanError("a ring must be a list of positions", rw)
        pts = [_position(p, f"{rw}[{k}]") for k, p in enumerate(ring)]
        if len(pts) < 4:
            raise PlanError(f"a ring needs at least 4 positions (closed), has {len(pts)}", rw)
        if pts[0] != pts[-1]:
            raise PlanError(
                f"ring is not closed: first position {list(pts[0])} differs from last "
                f"{list(pts[-1])}",
                rw,
            )
        out.append(pts)
    poly = Polygon(out[0], out[1:])
    reason = shapely.is_valid_reason(poly)
    if reason != "Valid Geometry":
        raise PlanError(_explain(reason), where)
    if poly.area <= 0.0:
        raise PlanError("polygon has no area", where)
    return out


_REASON = re.compile(r"^(?P<what>[^\[]+)\[(?P<x>[-0-9.eE+]+) (?P<y>[-0-9.eE+]+)\]")


def _explain(reason: str) -> str:
    m = _REASON.match(reason)
    if not m:
        return f"invalid polygon: {reason}"
    what = m.group("what").strip().lower()
    lon, lat = float(m.group("x")), float(m.group("y"))
    if "self-intersection" in what:
        what = "ring self-intersects"
    return f"invalid polygon: {what} near lon {lon:.7f}, lat {lat:.7f}"


def make_local(
    geo: GeoArea,
    origin: GeoPoint | None = None,
    starts: list[GeoPoint] | None = None,
    ground_alt_m: float | None = None,
) -> LocalArea:
    """The area in a local tangent plane at `origin` (default: the centre of its bounds).

    `starts` (from the command line) replace any start points in the GeoJSON. `ground_alt_m`
    (metres above mean sea level) is the origin's altitude if given.
    """
    all_pts = [p for _, rings in geo.areas for ring in rings for p in ring]
    lons = [p[0] for p in all_pts]
    lats = [p[1] for p in all_pts]
    if max(lons) - min(lons) > 180.0:
        raise PlanError("the area crosses the antimeridian; a local tangent plane cannot hold it")
    for reference in (*(starts or [])[:1], *([origin] if origin is not None else [])):
        _check_not_swapped(lons, lats, reference)
    if origin is None:
        origin = GeoPoint(0.5 * (min(lats) + max(lats)), 0.5 * (min(lons) + max(lons)), 0.0)
    if ground_alt_m is not None:
        origin = GeoPoint(origin.lat_deg, origin.lon_deg, ground_alt_m)
    plane = LocalTangentPlane(origin)

    def local(where: str, lon_lat: LonLat) -> Point:
        e, n, _ = plane.to_enu(GeoPoint(lon_lat[1], lon_lat[0], origin.alt_m))
        if math.hypot(e, n) > MAX_TANGENT_PLANE_RADIUS_M:
            raise PlanError(
                f"too large for a local tangent plane: a point is {math.hypot(e, n) / 1000:.1f} km "
                f"from the origin, more than {MAX_TANGENT_PLANE_RADIUS_M / 1000:.0f} km "
                "(split the area, or plan it in a projected CRS)",
                where,
            )
        return e, n

    def poly(where: str, rings: list[Ring]) -> Polygon:
        local_rings = [[local(where, p) for p in ring] for ring in rings]
        return Polygon(local_rings[0], local_rings[1:])

    area_polys = [poly(w, r) for w, r in geo.areas]
    union = shapely.union_all(area_polys)
    if isinstance(union, Polygon):
        area = union
    else:
        parts = list(getattr(union, "geoms", []))
        raise PlanError(
            f"the area is in {len(parts)} separate parts; plan each part on its own",
            ", ".join(w for w, _ in geo.areas),
        )
    no_fly = [poly(w, r) for w, r in geo.no_fly]

    # No tangent-plane radius check for launch points: the planner refuses one too far from the
    # area (5 km) or from the origin, naming it.
    def launch(lon_lat: LonLat) -> Point:
        e, n, _ = plane.to_enu(GeoPoint(lon_lat[1], lon_lat[0], origin.alt_m))
        return e, n

    if starts is not None:
        start_pts = [launch((s.lon_deg, s.lat_deg)) for s in starts]
        sysids: list[int | None] = [None] * len(start_pts)
    else:
        start_pts = [launch(p) for _, p, _ in geo.starts]
        sysids = [s for _, _, s in geo.starts]
    return LocalArea(
        origin, plane, area, no_fly, start_pts, sysids, no_fly_where=[w for w, _ in geo.no_fly]
    )


def _check_not_swapped(lons: list[float], lats: list[float], reference: GeoPoint) -> None:
    """PlanError if the area is far from a point given on the command line (a start point, the
    origin) but its [lat, lon] reading is near it."""
    plane = LocalTangentPlane(GeoPoint(reference.lat_deg, reference.lon_deg))
    lon_c, lat_c = 0.5 * (min(lons) + max(lons)), 0.5 * (min(lats) + max(lats))
    e, n, _ = plane.to_enu(GeoPoint(lat_c, lon_c))
    if math.hypot(e, n) <= MAX_TANGENT_PLANE_RADIUS_M or not -90.0 <= lon_c <= 90.0:
        return
    e, n, _ = plane.to_enu(GeoPoint(lon_c, lat_c))
    if math.hypot(e, n) <= MAX_TANGENT_PLANE_RADIUS_M:
        raise PlanError(
            "area coordinates look swapped: read as GeoJSON [longitude, latitude] the area is far "
            f"from {reference.lat_deg},{reference.lon_deg} (given on the command line), read as "
            "[latitude, longitude] it is next to it"
        )


def parse_starts(text: str) -> list[GeoPoint]:
    """'LAT,LON;LAT,LON;...' (degrees) as geodetic points; PlanError naming the bad one."""
    from swarmcore.geodesy import parse_lat_lon_alt

    out: list[GeoPoint] = []
    for i, part in enumerate(p for p in text.split(";") if p.strip()):
        try:
            out.append(parse_lat_lon_alt(part))
        except ConfigError as exc:
            raise PlanError(f"bad start point: {exc}", f"--starts point {i + 1}") from None
    if not out:
        raise PlanError("--starts holds no point (expected LAT,LON;LAT,LON;...)")
    return out


def parse_launch(text: str) -> list[GeoPoint]:
    """`--launch` 'LAT,LON[;LAT,LON...]' (degrees, latitude first) as points at height 0 (the
    ground altitude is `--ground-alt-m`); PlanError naming the bad one."""
    out: list[GeoPoint] = []
    parts = [p for p in text.split(";") if p.strip()]
    for i, part in enumerate(parts):
        where = f"--launch point {i + 1}"
        values = [v.strip() for v in part.split(",")]
        if len(values) != 2:
            raise PlanError(f"bad launch point: expected LAT,LON, got {part.strip()!r}", where)
        try:
            lat, lon = (float(v) for v in values)
            out.append(GeoPoint(lat, lon))
        except ValueError:
            raise PlanError(
                f"bad launch point: expected numbers LAT,LON, got {part.strip()!r}", where
            ) from None
        except ConfigError as exc:
            raise PlanError(f"bad launch point: {exc}", where) from None
    if not out:
        raise PlanError("--launch holds no point (expected LAT,LON[;LAT,LON...])")
    return out
