"""Vehicle states as the companion's telemetry tracker makes them, for unit tests."""

from __future__ import annotations

import math
from dataclasses import replace

from companion.vehicle.autopilot import Autopilot, FlightMode
from companion.vehicle.telemetry import LandedState, VehicleState
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from tests.support.plans import ORIGIN, SITE_GROUND_ALT_M


def vehicle_state(
    x_m: float = 0.0,
    y_m: float = 0.0,
    height_m: float = 0.0,
    *,
    t_s: float = 0.0,
    home_xy_m: tuple[float, float] | None = None,
    home_alt_m: float = SITE_GROUND_ALT_M,
    plan_ground_alt_m: float = SITE_GROUND_ALT_M,
    mode: FlightMode = FlightMode.HOLD,
    armed: bool = False,
    in_air: bool | None = None,
    battery: float | None = 0.9,
    autopilot: Autopilot = Autopilot.PX4,
    position_age_s: float = 0.0,
) -> VehicleState:
    """A vehicle `height_m` above its home (at `home_alt_m` above sea level), at (x, y) in the
    mission frame of a plan whose ground is `plan_ground_alt_m`."""
    hx, hy = home_xy_m if home_xy_m is not None else (x_m, y_m)
    origin = GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, plan_ground_alt_m)
    plane = LocalTangentPlane(origin)
    z_m = home_alt_m - plan_ground_alt_m + height_m
    geo = plane.to_geodetic(x_m, y_m, z_m)
    home = plane.to_geodetic(hx, hy, home_alt_m - plan_ground_alt_m)
    airborne = height_m > 0.5 if in_air is None else in_air
    return VehicleState(
        time_s=t_s, autopilot=autopilot, mode=mode, custom_mode=0, armed=armed or airborne,
        landed_state=LandedState.IN_AIR if airborne else LandedState.ON_GROUND,
        position_valid=True, x_m=x_m, y_m=y_m, z_m=z_m, vx_m_s=0.0, vy_m_s=0.0, vz_m_s=0.0,
        yaw_rad=0.0, omega_rad_s=0.0, lat_deg=geo.lat_deg, lon_deg=geo.lon_deg, alt_m=geo.alt_m,
        relative_alt_m=height_m, position_time_s=t_s - position_age_s,
        battery_remaining_frac=battery, battery_voltage_v=None, home=home,
    )


def moved(state: VehicleState, **changes: object) -> VehicleState:
    """The same state with some fields changed (`t_s` moves the position time along)."""
    t_s = changes.pop("t_s", None)
    if isinstance(t_s, float | int):
        changes.setdefault("time_s", float(t_s))
        changes.setdefault("position_time_s", float(t_s))
    return replace(state, **changes)  # type: ignore[arg-type]


NAN = math.nan
