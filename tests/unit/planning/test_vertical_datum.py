"""The plan's vertical datum: ground altitude from the flag, the origin, GeoJSON heights, or 0."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from groundstation.cli import main
from groundstation.planning.area_input import ground_altitude, parse_geojson
from swarmcore.plan import load_plan

from .test_bad_inputs import FIELD, LAT0, LON0, fc, polygon, rect_m, run_bad


def _with_heights(feature: dict[str, Any], heights: list[float]) -> dict[str, Any]:
    ring = feature["geometry"]["coordinates"][0]
    out = json.loads(json.dumps(feature))
    out["geometry"]["coordinates"][0] = [
        [*p, h] for p, h in zip(ring, [*heights, heights[0]], strict=True)
    ]
    return out


def _plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: Any, *extra: str
) -> tuple[float, list[str]]:
    """(the written plan's origin.alt_m, stderr lines) of a successful plan."""
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(content))
    out = tmp_path / "plan"
    code = main(
        ["plan", "--area", str(area), "--drones", "2", "--out", str(out), "--quiet", *extra]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 0, err
    err = [line for line in err if "mAh battery" not in line]  # the energy warnings: elsewhere
    plan = load_plan(out / "plan.yaml")
    assert plan.parameters.altitude_reference == "launch"
    assert plan.parameters.home_alt_tolerance_m == 25.0
    return plan.origin.alt_m, err


def test_ground_altitude_from_the_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    alt, err = _plan(tmp_path, capsys, fc(FIELD), "--ground-alt-m", "951.5")
    assert alt == 951.5
    assert err == []  # nothing to warn about


def test_ground_altitude_from_the_origin_altitude(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    alt, err = _plan(tmp_path, capsys, fc(FIELD), "--origin", f"{LAT0},{LON0},488")
    assert alt == 488.0 and err == []


def test_ground_altitude_from_geojson_heights(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    area = _with_heights(FIELD, [940.0, 950.0, 960.0, 950.0])
    alt, err = _plan(tmp_path, capsys, fc(area))
    assert alt == pytest.approx(950.0)  # the mean of the four corners (a ring closes on its first)
    assert len(err) == 1 and "note: ground altitude 950.0 m" in err[0]
    assert "ellipsoid" in err[0]  # RFC 7946's datum is said


def test_geojson_heights_spread_over_a_slope_warn(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    area = _with_heights(FIELD, [900.0, 950.0, 1000.0, 950.0])
    alt, err = _plan(tmp_path, capsys, fc(area))
    assert alt == pytest.approx(950.0)
    assert any("warning: the GeoJSON heights spread over 100 m" in line for line in err)


def test_without_any_height_the_ground_is_sea_level_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    alt, err = _plan(tmp_path, capsys, fc(FIELD))
    assert alt == 0.0
    assert len(err) == 1
    assert err[0].startswith("groundstation plan: warning: ground altitude 0 m above sea level")
    assert "real sites are not at sea level" in err[0] and "refuse a home" in err[0]


def test_some_heights_missing_is_sea_level_with_a_warning() -> None:
    area = fc(_with_heights(FIELD, [950.0] * 4), polygon(rect_m(100, 100, 150, 150), no_fly=True))
    geo = parse_geojson(area)
    assert (geo.positions, len(geo.heights_m)) == (8, 4)
    alt, warnings = ground_altitude(geo)
    assert alt == 0.0 and "only 4 of 8 GeoJSON positions have a height" in warnings[0]
    assert ground_altitude(geo, 12.5) == (12.5, [])  # the flag wins


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--ground-alt-m", "950", "--origin", f"{LAT0},{LON0},900"), "differ: give the ground"),
        (("--ground-alt-m", "12000"), "is not a site's elevation above sea level"),
        (("--ground-alt-m", "nan"), "is not a site's elevation"),
        (("--home-alt-tolerance", "0"), "home altitude tolerance must be a positive number"),
    ],
)
def test_bad_ground_altitudes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: tuple[str, ...], message: str
) -> None:
    err = run_bad(tmp_path, capsys, fc(FIELD), *extra)
    assert message in err


def test_the_heights_and_tolerance_reach_the_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(fc(FIELD)))
    out = tmp_path / "plan"
    argv = ["plan", "--area", str(area), "--drones", "2", "--out", str(out), "--quiet"]
    assert main([*argv, "--ground-alt-m", "488", "--home-alt-tolerance", "10"]) == 0
    plan = load_plan(out / "plan.yaml")
    assert plan.parameters.home_alt_tolerance_m == 10.0
    assert plan.home_offset_m(495.0) == pytest.approx(7.0)
    for drone in plan.drones.values():
        # Heights stay above the plan's ground: the companion shifts them by its home's offset.
        assert {k[3] for k in drone.trajectory.knots} == {20.0}
        assert drone.altitude_band_m == (15.0, 25.0)
