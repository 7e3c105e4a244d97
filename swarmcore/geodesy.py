"""Geodetic (WGS84) <-> local ENU tangent plane: the only place in the project that does it.

The mission frame is a local tangent plane at the plan's geodetic origin. pymap3d does the maths
(WGS84 ellipsoid, exact ECEF round trip).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from swarmcore.errors import ConfigError

# Beyond this distance from the origin a flat local frame misplaces points by more than the
# swarm's collision threshold allows; the planner refuses such areas (a projected CRS is the tool).
MAX_TANGENT_PLANE_RADIUS_M = 20_000.0


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A WGS84 point: latitude and longitude in degrees, altitude in metres above the ellipsoid."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        values = (self.lat_deg, self.lon_deg, self.alt_m)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"geodetic point has a non-finite value: {values}")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ConfigError(f"latitude {self.lat_deg} is outside [-90, 90]")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ConfigError(f"longitude {self.lon_deg} is outside [-180, 180]")


@dataclass(frozen=True, slots=True)
class LocalTangentPlane:
    """The mission frame: ENU metres about `origin`."""

    origin: GeoPoint

    def to_enu(self, point: GeoPoint) -> tuple[float, float, float]:
        """(east_m, north_m, up_m) of a geodetic point."""
        o = self.origin
        e, n, u = pymap3d.geodetic2enu(
            point.lat_deg, point.lon_deg, point.alt_m, o.lat_deg, o.lon_deg, o.alt_m
        )
        return (float(e), float(n), float(u))

    def to_geodetic(self, east_m: float, north_m: float, up_m: float) -> GeoPoint:
        """The geodetic point at ENU (east_m, north_m, up_m)."""
        o = self.origin
        lat, lon, alt = pymap3d.enu2geodetic(
            east_m, north_m, up_m, o.lat_deg, o.lon_deg, o.alt_m
        )
        return GeoPoint(float(lat), float(lon), float(alt))


def parse_lat_lon_alt(text: str) -> GeoPoint:
    """'LAT,LON[,ALT]' (degrees, degrees, metres) as a GeoPoint; ConfigError names what is wrong."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise ConfigError(f"expected LAT,LON[,ALT], got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(f"expected numbers in LAT,LON[,ALT], got {text!r}") from None
    return GeoPoint(*values)
