"""The `groundstation` command line: subcommands, help, progress and the summary table."""

from __future__ import annotations

import pytest
from shapely.geometry import box

from groundstation.cli import build_parser, main
from groundstation.planning import command
from groundstation.planning.planner import PlanOptions, plan_local
from swarmcore.geodesy import GeoPoint


def test_plan_is_a_subcommand_and_help_exits_zero(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["plan", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "--area" in out and "--drones" in out and "no_fly" in out


def test_no_subcommand_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == 2
    assert "COMMAND" in capsys.readouterr().err


def test_parser_defaults_are_the_papers() -> None:
    args = build_parser().parse_args(["plan", "--area", "a.geojson", "--out", "o"])
    assert (args.altitude, args.fov, args.orbit_rate, args.sigma_ca) == (20.0, 90.0, 5.0, 10.0)


def test_progress_appears_only_on_long_plans(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    now = [100.0]
    monkeypatch.setattr(command.time, "monotonic", lambda: now[0])
    progress = command._Progress(enabled=True)
    progress("coverage", 1, 10)  # at once: quiet
    now[0] += 2.0
    progress("coverage", 5, 10)
    now[0] += 0.1
    progress("coverage", 6, 10)  # too soon after the last line
    progress("coverage", 10, 10)  # the last one always shows
    err = capsys.readouterr().err.splitlines()
    assert err == ["  coverage: 5/10 (2.0 s)", "  coverage: 10/10 (2.1 s)"]


def test_summary_table_has_a_row_per_drone_and_a_total() -> None:
    result = plan_local(box(0, 0, 600, 100), [], 3, GeoPoint(42.6, 13.3), PlanOptions())
    lines = command.summary_table(result).splitlines()
    assert lines[0].split()[:3] == ["drone", "area", "m2"]
    rows = [ln.split() for ln in lines if ln and ln.split()[0] in {"1", "2", "3", "all"}]
    assert [r[0] for r in rows] == ["1", "2", "3", "all"]
    assert rows[-1][1] == "60000"  # total area, m^2
    assert rows[0][7] == "100.00%"
    assert rows[0][4] == "0"  # no launch points: no transit back
