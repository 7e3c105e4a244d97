"""Frame and geodesy conversions: the facts in DESIGN.md, checked."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmcore.errors import ConfigError
from swarmcore.frames import (
    command_enu_to_ned,
    command_ned_to_enu,
    wrap_pi,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from swarmcore.geodesy import GeoPoint, LocalTangentPlane, parse_lat_lon_alt

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)


def test_command_mapping_matches_design() -> None:
    # u = [vx east, vy north, vz up, omega CCW] -> [vn, ve, vd, yaw rate CW]
    assert command_enu_to_ned(1.0, 2.0, 3.0, 0.5) == (2.0, 1.0, -3.0, -0.5)


@given(finite, finite, finite, finite)
def test_command_round_trip(vx: float, vy: float, vz: float, w: float) -> None:
    assert command_ned_to_enu(*command_enu_to_ned(vx, vy, vz, w)) == (vx, vy, vz, w)


@pytest.mark.parametrize(
    ("psi_enu", "yaw_ned"),
    [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, -math.pi)],
)
def test_yaw_conversion(psi_enu: float, yaw_ned: float) -> None:
    # East is 90 deg in NED; north is 0.
    assert wrap_pi(yaw_enu_to_ned(psi_enu) - yaw_ned) == pytest.approx(0.0, abs=1e-12)
    assert wrap_pi(yaw_ned_to_enu(yaw_ned) - psi_enu) == pytest.approx(0.0, abs=1e-12)


def test_tangent_plane_axes_and_round_trip() -> None:
    ltp = LocalTangentPlane(GeoPoint(42.0, 12.0, 0.0))
    east, north, _up = ltp.to_enu(GeoPoint(42.0, 12.001, 0.0))
    assert east == pytest.approx(82.8, abs=0.5)
    assert abs(north) < 0.1
    east, north, _ = ltp.to_enu(GeoPoint(42.001, 12.0, 0.0))
    assert north == pytest.approx(111.1, abs=0.5)
    back = ltp.to_geodetic(123.0, -45.0, 20.0)
    assert ltp.to_enu(back) == pytest.approx((123.0, -45.0, 20.0), abs=1e-6)


@pytest.mark.parametrize("text", ["42", "a,b", "91,0", "0,181", "1,2,3,4", "nan,0"])
def test_bad_lat_lon_alt_is_a_config_error(text: str) -> None:
    with pytest.raises(ConfigError):
        parse_lat_lon_alt(text)
