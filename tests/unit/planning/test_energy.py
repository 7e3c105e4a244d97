"""The planner's energy model: vehicle profiles, flight time and charge, fit and sorties."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest
from shapely.geometry import LineString, box

from groundstation.cli import main
from groundstation.planning.energy import (
    DEFAULT_PROFILE,
    EventBudget,
    event_flight,
    knots_flight,
    landing_flight,
    load_profile,
)
from groundstation.planning.planner import PlanOptions, plan_local
from groundstation.scenario import PAPER_ORIGIN, paper_area_geojson
from swarmcore.errors import ConfigError, PlanError
from swarmcore.geodesy import GeoPoint
from swarmcore.plan import VehicleProfile, load_plan

VEHICLES = Path(__file__).resolve().parents[3] / "deploy" / "vehicles"
ORIGIN = GeoPoint(42.6, 13.3)


def _profile(**fields: object) -> VehicleProfile:
    return VehicleProfile.model_validate(fields)


# --- profiles ---------------------------------------------------------------------------------


def test_the_default_profile_file_is_the_code_default() -> None:
    loaded = load_profile(VEHICLES / "arducopter-sitl-quad.yaml")
    assert loaded == DEFAULT_PROFILE
    # ArduCopter SITL's default quad: 3300 mAh at 28 A is 10 % every 40 s, ~7 min to empty.
    minutes = loaded.capacity_mah / 1000.0 / loaded.hover_current_a * 60.0
    assert 6.5 < minutes < 7.5
    big = load_profile(VEHICLES / "quad-10ah.yaml")
    assert big.capacity_mah == 10_000.0 and big.hover_current_a == loaded.hover_current_a


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("capacity_mah: -5\n", ["capacity_mah", "greater than 0"]),
        ("reserve_frac: 1.5\n", ["reserve_frac", "less than 1"]),
        ("hover_current: 20\n", ["hover_current", "Extra inputs"]),
        ("capacity_mah: lots\n", ["capacity_mah", "number"]),
        ("capacity_mah: .nan\n", ["capacity_mah", "finite"]),
        ("- 1\n- 2\n", ["not a mapping"]),
        ("capacity_mah: [1,\n", ["cannot read vehicle profile"]),
    ],
)
def test_a_bad_profile_is_one_line_naming_the_field(
    tmp_path: Path, text: str, words: list[str]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_profile(path)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_a_bad_profile_on_the_command_line_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(paper_area_geojson(3)))
    bad = tmp_path / "bad.yaml"
    bad.write_text("capacity_mah: 0\n")
    out = tmp_path / "plan"
    code = main(["plan", "--area", str(area), "--out", str(out), "--vehicle-profile", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and not out.exists()
    assert len(err) == 1 and err[0].startswith("groundstation plan: error: bad vehicle profile")
    missing = tmp_path / "missing.yaml"
    code = main(["plan", "--area", str(area), "--out", str(out), "--vehicle-profile", str(missing)])
    assert code != 0 and not out.exists()
    assert "cannot read vehicle profile" in capsys.readouterr().err


# --- the flight-time and charge estimate ------------------------------------------------------


def test_flight_time_and_charge_of_a_rectangle_by_hand() -> None:
    """One drone, no launch point, a 100 m x 40 m field at 20 m: the 40 m swath covers it in
    one lane; the lane is pulled in by the footprint's along-track reach (20 m at each end),
    so the trajectory is one 60 m leg: accelerate 5 s (12.5 m), cruise 35 m in 7 s, stop in 5 s
    = 17 s."""
    profile = _profile(
        capacity_mah=1000.0,
        hover_current_a=20.0,
        cruise_current_a=30.0,
        climb_current_a=40.0,
        descent_current_a=10.0,
        reserve_frac=0.2,
    )
    opts = PlanOptions(vehicle=profile, budget_targets=0)
    result = plan_local(box(0, 0, 100, 40), [], 1, ORIGIN, opts)
    drone = result.plan.drones[1]
    knots = drone.trajectory.knots
    assert [k[0] for k in knots] == pytest.approx([0.0, 5.0, 12.0, 17.0])
    assert math.dist(knots[0][1:3], knots[-1][1:3]) == pytest.approx(60.0)
    # Ramps at a mean speed of 2.5 m/s draw 20 + 10 x 2.5 / 5 = 25 A; cruise 30 A.
    trajectory_mah = (2 * 5.0 * 25.0 + 7.0 * 30.0) / 3.6
    climb_s, climb_mah = 20.0 / 2.5, 8.0 * 40.0 / 3.6
    land_s = 10.0 / 1.5 + 10.0 / 0.5  # fast to 10 m, then slowly
    land_mah = land_s * 10.0 / 3.6
    energy = drone.energy
    assert energy is not None
    assert energy.flight_time_s == pytest.approx(17.0 + climb_s + land_s, abs=0.05)
    assert energy.event_time_s == 0.0
    assert energy.charge_mah == pytest.approx(trajectory_mah + climb_mah + land_mah, abs=0.05)
    assert energy.battery_share == pytest.approx(energy.charge_mah / 1000.0, abs=1e-4)
    assert energy.fits  # about 23 % of 1000 mAh
    assert result.plan.vehicle == profile


def test_turns_on_the_spot_draw_the_turn_current() -> None:
    profile = _profile(hover_current_a=20.0, turn_current_a=36.0)
    knots = [(0.0, 0.0, 0.0, 20.0, 0.0, 0.0), (3.0, 0.0, 0.0, 20.0, 1.5708, 0.0)]
    flight = knots_flight(profile, knots)
    assert (flight.time_s, flight.charge_mah) == pytest.approx((3.0, 3.0 * 36.0 / 3.6))
    hover = knots_flight(_profile(hover_current_a=20.0), knots)
    assert hover.charge_mah == pytest.approx(3.0 * 20.0 / 3.6)


def test_landing_below_the_slow_height_is_all_slow() -> None:
    assert landing_flight(DEFAULT_PROFILE, 6.0).time_s == pytest.approx(6.0 / 0.5)


def test_the_events_allowance_is_the_finder_or_a_recruit_whichever_is_longer() -> None:
    near = EventBudget(targets=1, reach_m=100.0, speed_m_s=5.0, orbit_s=72.0, hold_s=10.0)
    # Finder: 72 s orbit + 20 s waiting for the ring + 10 s hold; recruit: 40 s + 10 s.
    assert event_flight(DEFAULT_PROFILE, near).time_s == pytest.approx(102.0)
    far = EventBudget(targets=2, reach_m=500.0, speed_m_s=5.0, orbit_s=72.0, hold_s=10.0)
    assert event_flight(DEFAULT_PROFILE, far).time_s == pytest.approx(2 * (200.0 + 10.0))
    assert event_flight(DEFAULT_PROFILE, EventBudget(targets=0)).time_s == 0.0


# --- the paper's mission ----------------------------------------------------------------------


def _plan_paper(tmp_path: Path, *extra: str) -> tuple[int, Path]:
    area = tmp_path / "paper.geojson"
    area.write_text(json.dumps(paper_area_geojson(3)))
    out = tmp_path / "plan"
    # As `groundstation simulate` plans it (groundstation/simulate.py).
    argv = [
        "plan",
        "--area",
        str(area),
        "--drones",
        "3",
        "--out",
        str(out),
        "--mission-id",
        "paper",
        "--recruit-distance",
        "1000",
        "--ground-alt-m",
        "950",
        "--origin",
        f"{PAPER_ORIGIN.lat_deg},{PAPER_ORIGIN.lon_deg}",
        *extra,
    ]
    code = main(argv)
    return code, out


def test_the_papers_mission_does_not_fit_the_default_quad_and_fits_a_10_ah_pack(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _plan_paper(tmp_path)
    captured = capsys.readouterr()
    assert code == 0  # a plan that does not fit is a warning, not an error
    plan = load_plan(out / "plan.yaml")
    assert plan.vehicle == DEFAULT_PROFILE
    warnings = [ln for ln in captured.err.splitlines() if "warning: drone" in ln]
    assert len(warnings) == 3
    for sysid, drone in plan.drones.items():
        energy = drone.energy
        assert energy is not None and not energy.fits
        # Even the patrol alone takes most of the pack: the real copters returned before the end.
        assert energy.flight_time_s > drone.trajectory.duration_s
        assert energy.battery_share > 1.0 - DEFAULT_PROFILE.reserve_frac
        assert f"drone {sysid}'s flight needs {100 * energy.battery_share:.0f} %" in captured.err
    table = _energy_rows(captured.out)
    assert [r[0] for r in table] == ["1", "2", "3"]
    for row in table:
        assert row[-1] == "NO"
        energy = plan.drones[int(row[0])].energy
        assert energy is not None and row[5] == f"{100 * energy.battery_share:.1f}%"

    code, out = _plan_paper(
        tmp_path, "--vehicle-profile", str(VEHICLES / "quad-10ah.yaml"), "--force"
    )
    captured = capsys.readouterr()
    assert code == 0 and "warning: drone" not in captured.err
    plan = load_plan(out / "plan.yaml")
    assert all(d.energy is not None and d.energy.fits for d in plan.drones.values())
    assert [r[-1] for r in _energy_rows(captured.out)] == ["yes", "yes", "yes"]


def _energy_rows(stdout: str) -> list[list[str]]:
    """The energy table's rows: drone, flight, events, total, charge, battery, fits."""
    lines = stdout.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.split()[:2] == ["drone", "flight"])
    rows = []
    for line in lines[start + 2 :]:
        parts = line.split()
        if len(parts) != 7:
            break
        rows.append(parts)
    return rows


def test_the_table_shows_flight_time_and_share_per_region(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _plan_paper(tmp_path, "--budget-targets", "0")
    captured = capsys.readouterr()
    assert code == 0
    assert "energy: arducopter-sitl-quad, 3300 mAh, reserve 20 %" in captured.out
    plan = load_plan(out / "plan.yaml")
    for row in _energy_rows(captured.out):
        energy = plan.drones[int(row[0])].energy
        assert energy is not None
        minutes, seconds = row[1].split(":")
        assert int(minutes) * 60 + int(seconds) == int(energy.flight_time_s)
        assert row[2] == "0:00"
        assert float(row[4]) == pytest.approx(energy.charge_mah, abs=0.5)
        # The patrol alone: 4 min of the default quad's 7, with the 20 % reserve: it fits.
        assert row[-1] == "yes"


# --- sorties ----------------------------------------------------------------------------------


def test_sorties_split_the_patrol_into_flights_that_fit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _plan_paper(tmp_path, "--recruit-distance", "300", "--fit-battery", "sorties")
    captured = capsys.readouterr()
    assert code == 0 and "warning: drone" not in captured.err
    plan = load_plan(out / "plan.yaml")
    usable = 1.0 - DEFAULT_PROFILE.reserve_frac
    keep_in = plan.keep_in_polygon().as_shapely()
    for drone in plan.drones.values():
        assert drone.energy is not None and not drone.energy.fits  # in one flight it would not
        sorties = drone.sorties
        assert len(sorties) >= 2
        traj = drone.trajectory
        assert sorties[0].patrol_from_s == traj.start_time_s
        assert sorties[-1].patrol_to_s == traj.end_time_s
        for s in sorties:
            assert s.energy.fits and s.energy.battery_share <= usable
            assert s.energy.event_time_s == drone.energy.event_time_s
        window = drone.patrol_window_s
        assert window is not None
        for a, b in itertools.pairwise(sorties):
            assert a.patrol_to_s == b.patrol_from_s
            assert window[0] < a.patrol_to_s < window[1]
            (x, y, _, _), _ = traj.sample(a.patrol_to_s)
            # The way from the launch point to the break point and back is inside the keep-in.
            line = LineString([drone.start_m, (x, y)])
            assert keep_in.buffer(1e-6).covers(line)
        # Together the sorties fly the whole trajectory; each repeats climb and landing.
        climb_land = 20.0 / 2.5 + 10.0 / 1.5 + 10.0 / 0.5
        assert sum(s.energy.flight_time_s for s in sorties) > drone.energy.flight_time_s
        assert sum(s.energy.flight_time_s - climb_land for s in sorties) >= traj.duration_s - 1.0
    rows = _energy_rows(captured.out)
    assert rows[0][0] == "1.1" and all(r[-1] == "yes" for r in rows)
    # plan.geojson shows the added transits: back from each break point and out to it again.
    features = json.loads((out / "plan.geojson").read_text())["features"]
    for sysid, drone in plan.drones.items():
        added = [
            f
            for f in features
            if f["properties"].get("kind") == "sortie_transit" and f["properties"]["drone"] == sysid
        ]
        assert len(added) == 2 * (len(drone.sorties) - 1)


def test_sorties_that_cannot_fit_are_an_error_and_nothing_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text("name: tiny\ncapacity_mah: 500\n")
    code, out = _plan_paper(tmp_path, "--vehicle-profile", str(tiny), "--fit-battery", "sorties")
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and not out.exists()
    assert len(err) == 1 and "cannot split the patrol into sorties" in err[0]


def test_without_the_flag_a_plan_that_does_not_fit_has_no_sorties() -> None:
    opts = PlanOptions(vehicle=_profile(capacity_mah=300.0))
    result = plan_local(box(0, 0, 600, 100), [], 3, ORIGIN, opts)
    assert all(not d.sorties for d in result.plan.drones.values())
    assert len(result.warnings) == 3 and "more than the 80 % usable" in result.warnings[0]


def test_a_bad_fit_mode_or_budget_is_refused() -> None:
    with pytest.raises(PlanError, match="fit-battery"):
        plan_local(box(0, 0, 600, 100), [], 3, ORIGIN, PlanOptions(fit_battery="regions"))
    with pytest.raises(PlanError, match="targets budgeted"):
        plan_local(box(0, 0, 600, 100), [], 3, ORIGIN, PlanOptions(budget_targets=-1))


# --- the plan format --------------------------------------------------------------------------


def test_a_plan_written_before_the_energy_fields_loads_without_them() -> None:
    old = load_plan(Path(__file__).parent / "data" / "plan_v1_46b77ee.yaml")
    assert old.vehicle is None
    assert all(d.energy is None and d.sorties == [] for d in old.drones.values())


def test_sorties_must_follow_each_other_over_the_whole_trajectory(tmp_path: Path) -> None:
    opts = PlanOptions(
        vehicle=_profile(capacity_mah=1500.0), fit_battery="sorties", budget_targets=0
    )
    plan = plan_local(box(0, 0, 200, 100), [], 1, ORIGIN, opts).plan
    drone = plan.drones[1]
    assert len(drone.sorties) >= 2
    data = plan.model_dump(mode="json")
    data["drones"]["1"]["sorties"][1]["patrol_from_s"] += 5.0  # a gap between two sorties
    with pytest.raises(ValueError, match="sorties must follow each other"):
        type(plan).model_validate(data)


def test_a_cruise_speed_beyond_the_profiles_is_a_warning() -> None:
    opts = PlanOptions(vehicle=_profile(cruise_speed_m_s=3.0), budget_targets=0)
    result = plan_local(box(0, 0, 200, 100), [], 1, ORIGIN, opts)
    assert any("beyond the vehicle profile's 3 m/s" in w for w in result.warnings)
    assert not plan_local(box(0, 0, 200, 100), [], 1, ORIGIN, PlanOptions()).warnings


def test_sortie_transits_go_round_a_no_fly_zone_inside_the_keep_in() -> None:
    """A no-fly zone between the launch point and the far part of the area: the way to and from
    a break point goes round it, and the keep-in holds it."""
    zone = box(150, -10, 250, 60)
    opts = PlanOptions(
        vehicle=_profile(capacity_mah=2000.0), fit_battery="sorties", budget_targets=0
    )
    result = plan_local(box(0, 0, 400, 200), [zone], 1, ORIGIN, opts, [(200.0, -30.0)])
    drone = result.plan.drones[1]
    assert len(drone.sorties) >= 2
    legs = result.sortie_legs[1]
    assert legs
    keep_in = result.plan.keep_in_polygon().as_shapely().buffer(1e-6)
    inner = zone.buffer(-0.01)
    detours = 0
    for leg in legs:
        line = LineString(leg)
        assert not line.intersects(inner)
        assert keep_in.covers(line)
        detours += LineString([leg[0], leg[-1]]).intersects(inner)
    assert detours > 0  # the straight way would have crossed the zone


def test_the_charge_up_to_any_time_adds_up_and_grows() -> None:
    from groundstation.planning.energy import _Along

    profile = _profile(hover_current_a=20.0, cruise_current_a=30.0, turn_current_a=25.0)
    traj = plan_local(box(0, 0, 200, 100), [], 1, ORIGIN, PlanOptions()).plan.drones[1].trajectory
    along = _Along(profile, traj)
    whole = knots_flight(profile, traj.knots)
    end = traj.end_time_s
    assert along.flight_to(end).charge_mah == pytest.approx(whole.charge_mah)
    previous = 0.0
    for i in range(1, 200):
        t = end * i / 200
        head, tail = along.between(0.0, t), along.between(t, end)
        assert head.time_s == pytest.approx(t)
        assert head.charge_mah + tail.charge_mah == pytest.approx(whole.charge_mah)
        assert head.charge_mah >= previous
        previous = head.charge_mah
        # Current between the hover (or turn) current and the cruise current.
        assert 20.0 * t / 3.6 - 1e-6 <= head.charge_mah <= 30.0 * t / 3.6 + 1e-6
