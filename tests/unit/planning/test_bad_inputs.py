"""Every bad input: exit code 1, one line on stderr naming what and where, nothing written."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from groundstation.cli import main

LON0, LAT0 = 13.29, 42.63
M_PER_DEG_LAT = 111_132.0
M_PER_DEG_LON = M_PER_DEG_LAT * math.cos(math.radians(LAT0))


def ring_m(points_m: list[tuple[float, float]]) -> list[list[float]]:
    """A closed lon/lat ring from points in metres east/north of (LON0, LAT0)."""
    ring = [[LON0 + x / M_PER_DEG_LON, LAT0 + y / M_PER_DEG_LAT] for x, y in points_m]
    return [*ring, ring[0]]


def rect_m(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return ring_m([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def polygon(*rings: list[list[float]], **props: Any) -> dict[str, Any]:
    return {
        "type": "Feature",
        "properties": props,
        "geometry": {"type": "Polygon", "coordinates": list(rings)},
    }


def point_m(x: float, y: float, **props: Any) -> dict[str, Any]:
    lon, lat = LON0 + x / M_PER_DEG_LON, LAT0 + y / M_PER_DEG_LAT
    return {
        "type": "Feature",
        "properties": props,
        "geometry": {"type": "Point", "coordinates": [lon, lat]},
    }


def fc(*features: dict[str, Any]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": list(features)}


FIELD = polygon(rect_m(0, 0, 600, 300))


def run_bad(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: Any, *extra: str, drones: str = "3"
) -> str:
    area = tmp_path / "area.geojson"
    area.write_text(content if isinstance(content, str) else json.dumps(content))
    out = tmp_path / "out"
    argv = ["plan", "--area", str(area), "--out", str(out), "--quiet", *extra]
    if drones:
        argv += ["--drones", drones]
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 1, err
    assert "\n" not in err, err
    assert err.startswith("groundstation plan: error: ")
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["area.geojson"]  # no temp left
    return err


@pytest.mark.parametrize(
    ("content", "message", "where"),
    [
        ('{"type": "Polygon", "coordinates": [[[13.2, 42.6], ', "not GeoJSON: invalid JSON", ":1:"),
        ("[1, 2, 3]", "not GeoJSON", "area.geojson"),
        ({"type": "Topology", "objects": {}}, "wrong GeoJSON type 'Topology'", "area.geojson"),
        (
            fc(
                {
                    "type": "Feature",
                    "properties": {},
                    "geometry": {"type": "LineString", "coordinates": [[13.2, 42.6], [13.3, 42.6]]},
                }
            ),
            "wrong geometry type 'LineString'",
            "features[0].geometry",
        ),
        (
            fc(polygon(rect_m(0, 0, 600, 300)[:-1])),
            "ring is not closed",
            "features[0].geometry.coordinates[0]",
        ),
        (fc(polygon(rect_m(0, 0, 600, 300)[:3])), "at least 4 positions", "coordinates[0]"),
        (
            fc(polygon(ring_m([(0, 0), (600, 300), (600, 0), (0, 300)]))),  # a bow tie
            "ring self-intersects near lon 13.293",
            "features[0].geometry.coordinates",
        ),
        (
            # Tokyo written [lat, lon]: latitude 139.7 cannot be
            fc(polygon([[35.68, 139.70], [35.69, 139.70], [35.69, 139.71], [35.68, 139.70]])),
            "coordinates look swapped",
            "coordinates[0][0]",
        ),
        (
            {
                "type": "Polygon",
                "coordinates": [[[200.0, 10.0], [201.0, 10.0], [201.0, 11.0], [200.0, 10.0]]],
            },
            "out of the WGS84 range",
            "geometry.coordinates[0][0]",
        ),
        (
            fc(polygon([[13.2, 42.6], ["east", 42.6], [13.3, 42.7], [13.2, 42.6]])),
            "[longitude, latitude] numbers",
            "coordinates[0][1]",
        ),
        (fc(point_m(0, 0)), "no area", "area.geojson"),
        (
            fc(FIELD, polygon(rect_m(100, 100, 200, 200), no_fly="yes")),
            "'no_fly' must be true or false",
            "features[1]",
        ),
        (fc(polygon(rect_m(0, 0, 60, 60))), "too small for 3 drones", ""),
        (
            fc(polygon(rect_m(0, 0, 50_000, 300))),
            "too large for a local tangent plane",
            "features[0].geometry",
        ),
        (
            fc(FIELD, polygon(rect_m(-10, -10, 610, 310), no_fly=True)),
            "no-fly zones and holes cover the whole area",
            "",
        ),
        (
            fc(FIELD, polygon(rect_m(290, -10, 310, 310), no_fly=True)),
            "flyable area is in 2 separate parts",
            "",
        ),
        (
            fc(polygon(rect_m(0, 0, 300, 300)), polygon(rect_m(1000, 0, 1300, 300))),
            "2 separate parts",
            "",
        ),
        (
            fc(
                FIELD,
                polygon(rect_m(100, 100, 200, 200), no_fly=True),
                point_m(150, 150),
                point_m(0, -50),
                point_m(50, -50),
            ),
            "launch point 1 (drone 1) is inside a no-fly zone",
            "features[1].geometry",
        ),
        (fc(FIELD, point_m(0, -50), point_m(50, -50)), "2 start points for 3 drones", ""),
        (
            fc(FIELD, point_m(0, -50, drone=4), point_m(50, -50), point_m(90, -50, drone=6)),
            "either every start point or none has a 'drone' property",
            "area.geojson",
        ),
        (
            fc(
                FIELD,
                point_m(0, -50, drone=4),
                point_m(50, -50, drone=4),
                point_m(90, -50, drone=6),
            ),
            "3 distinct drone ids, got [4, 4, 6]",
            "",
        ),
        (fc(FIELD, point_m(0, -50, drone=0)), "MAVLink system id 1..255", "features[1]"),
    ],
)
def test_bad_area_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: Any, message: str, where: str
) -> None:
    err = run_bad(tmp_path, capsys, content)
    assert message in err
    assert where in err


def test_swapped_area_is_recognised_from_the_start_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    swapped = fc(polygon([[lat, lon] for lon, lat in rect_m(0, 0, 600, 300)]))
    starts = f"{LAT0},{LON0};{LAT0},{LON0 + 0.001};{LAT0},{LON0 + 0.002}"
    err = run_bad(tmp_path, capsys, swapped, "--starts", starts)
    assert "area coordinates look swapped" in err


def test_swapped_area_is_recognised_from_the_origin(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    swapped = fc(polygon([[lat, lon] for lon, lat in rect_m(0, 0, 600, 300)]))
    err = run_bad(tmp_path, capsys, swapped, "--origin", f"{LAT0},{LON0}")
    assert "area coordinates look swapped" in err


def test_area_too_small_for_one_footprint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = run_bad(tmp_path, capsys, fc(polygon(rect_m(0, 0, 30, 30))), drones="1")
    assert "less than one camera footprint" in err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--overlap", "1.5"), "side overlap must be in [0, 1)"),
        (("--altitude-band", "-1"), "altitude band must be >= 0 m"),
        (("--speed", "90"), "too fast to see a target in 5 successive frames"),
        (("--altitude", "-5"), "altitude -5.0 m must be above the ground"),
        (("--fov", "80", "--gimbal-pitch", "-30"), "sees the horizon"),
        (("--starts", "42.63,13.29;91,13.3;42.63,13.30"), "--starts point 2"),
        (("--origin", "42.63"), "bad --origin"),
        (("--sysids", "1,2,x"), "--sysids must be comma-separated integers"),
        (("--sysids", "1,2,2"), "3 distinct drone ids"),
        (("--sysids", "1,2,300"), "1..255"),
    ],
)
def test_bad_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: tuple[str, ...], message: str
) -> None:
    err = run_bad(tmp_path, capsys, fc(FIELD), *extra)
    assert message in err


def test_drone_count_is_needed_without_start_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = run_bad(tmp_path, capsys, fc(FIELD), drones="")
    assert "give --drones N" in err


def test_missing_area_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(
        ["plan", "--area", str(tmp_path / "nope.geojson"), "--drones", "3", "--out", str(out)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 1 and "cannot read the area file" in err and "nope.geojson" in err
    assert not out.exists()


def test_non_empty_output_is_kept_unless_it_is_an_earlier_plan_and_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A folder the planner did not make is never replaced, --force or not; an earlier plan
    directory (it carries the planner's marker) is replaced with --force only."""
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(fc(FIELD)))
    out = tmp_path / "out"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    base = ["plan", "--area", str(area), "--drones", "3", "--out", str(out), "--quiet"]
    for extra in ([], ["--force"]):
        code = main([*base, *extra])
        err = capsys.readouterr().err.strip()
        assert code == 1 and "not a directory made by groundstation plan" in err
        assert "\n" not in err and "nothing deleted" in err
        assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["area.geojson", "out"]
    plans = tmp_path / "plans"
    again = ["plan", "--area", str(area), "--drones", "3", "--out", str(plans), "--quiet"]
    assert main(again) == 0
    capsys.readouterr()
    assert main(again) == 1
    assert "use --force" in capsys.readouterr().err
    code = main([*again, "--force"])
    assert code == 0 and (plans / "plan.yaml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["area.geojson", "out", "plans"]


def test_a_failure_while_writing_leaves_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("groundstation.planning.outputs.draw_preview", broken)
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(fc(FIELD)))
    with pytest.raises(OSError, match="disk full"):
        main(
            [
                "plan",
                "--area",
                str(area),
                "--drones",
                "3",
                "--out",
                str(tmp_path / "out"),
                "--quiet",
            ]
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["area.geojson"]
