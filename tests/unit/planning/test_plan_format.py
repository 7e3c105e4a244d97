"""plan.yaml: round trip, digest, validation errors, atomic save, the trajectory evaluator."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from swarmcore.errors import PlanError
from swarmcore.plan import (
    DronePlan,
    MissionParameters,
    Origin,
    Plan,
    PolygonENU,
    Trajectory,
    drone_digest,
    load_plan,
    plan_digest,
    plan_from_yaml,
    plan_to_yaml,
    save_plan,
)

DOC_KNOTS = [
    (0.0, 0.0, 0.0, 20.0, 0.0, 0.0),
    (4.0, 8.0, 0.0, 20.0, 0.0, 4.0),
    (10.0, 32.0, 0.0, 20.0, 0.0, 4.0),
    (14.0, 40.0, 0.0, 20.0, 0.0, 0.0),
    (17.0, 40.0, 0.0, 20.0, math.pi / 2, 0.0),
    (27.0, 40.0, 30.0, 20.0, math.pi / 2, 0.0),  # both speeds zero: linear fraction
]


def _plan(sysids: tuple[int, ...] = (1, 2)) -> Plan:
    drones = {
        s: DronePlan(
            sysid=s,
            region=[
                PolygonENU(
                    exterior=[(0.0, 0.0), (200.0, 0.0), (200.0, 100.0), (0.0, 100.0)],
                    holes=[[(50.0, 50.0), (60.0, 50.0), (60.0, 60.0)]],
                )
            ],
            no_fly=[PolygonENU(exterior=[(50.0, 50.0), (60.0, 50.0), (60.0, 60.0)])],
            altitude_band_m=(15.0, 25.0),
            start_m=(-10.0 * s, 1.0 / 3.0),
            trajectory=Trajectory(knots=DOC_KNOTS),
        )
        for s in sysids
    }
    return Plan(
        mission_id="test-mission",
        origin=Origin(lat_deg=45.1, lon_deg=7.6, alt_m=250.0),
        parameters=MissionParameters(swath_m=40.0, lane_spacing_m=32.0),
        drones=drones,
    )


def test_docstring_example_is_what_sample_returns() -> None:
    traj = Trajectory(knots=DOC_KNOTS)
    pose, rate = traj.sample(12.0)
    assert pose == pytest.approx((38.0, 0.0, 20.0, 0.0))
    assert rate == pytest.approx((2.0, 0.0, 0.0, 0.0))
    assert traj.duration_s == 27.0
    pose, rate = traj.sample(15.5)  # half-way through the turn on the spot
    assert pose == pytest.approx((40.0, 0.0, 20.0, math.pi / 4))
    assert rate == pytest.approx((0.0, 0.0, 0.0, (math.pi / 2) / 3.0))


def test_sample_holds_before_start_and_after_end() -> None:
    traj = Trajectory(knots=DOC_KNOTS)
    assert traj.sample(-5.0) == ((0.0, 0.0, 20.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    pose, rate = traj.sample(1e6)
    assert pose == pytest.approx((40.0, 30.0, 20.0, math.pi / 2))
    assert rate == (0.0, 0.0, 0.0, 0.0)


def test_sample_is_continuous_and_rate_is_its_derivative() -> None:
    traj = Trajectory(knots=DOC_KNOTS)
    dt = 1e-5
    t = -1.0
    while t < 28.0:
        p0, r0 = traj.sample(t)
        p1, _ = traj.sample(t + dt)
        assert math.dist(p0[:3], p1[:3]) < 5.0 * dt * 4.0 + 1e-9  # speed <= 4 m/s
        on_knot = any(abs(t - k[0]) < 2 * dt or abs(t + dt - k[0]) < 2 * dt for k in DOC_KNOTS)
        if not on_knot:
            for i in range(3):
                assert (p1[i] - p0[i]) / dt == pytest.approx(r0[i], abs=1e-3)
        t += 0.0371


def test_sample_wraps_yaw_but_interpolates_unwrapped() -> None:
    traj = Trajectory(
        knots=[(0.0, 0.0, 0.0, 5.0, 3.0, 0.0), (1.0, 0.0, 0.0, 5.0, 3.4, 0.0)]
    )  # through +pi the short way
    pose, rate = traj.sample(0.75)
    assert -math.pi <= pose[3] < math.pi
    assert pose[3] == pytest.approx(3.3 - 2 * math.pi)
    assert rate[3] == pytest.approx(0.4)


def test_round_trip_keeps_plan_and_digest(tmp_path: Path) -> None:
    plan = _plan()
    path = tmp_path / "plan.yaml"
    save_plan(plan, path)
    loaded = load_plan(path)
    assert loaded == plan
    assert plan_digest(loaded) == plan_digest(plan)
    assert drone_digest(loaded, 2) == drone_digest(plan, 2)
    assert list(tmp_path.iterdir()) == [path]  # no temp file left behind


def test_digest_changes_with_content() -> None:
    a, b = _plan((1, 2)), _plan((1, 3))
    assert plan_digest(a) != plan_digest(b)
    assert drone_digest(a, 1) == drone_digest(b, 1)
    assert drone_digest(a, 1) != drone_digest(a, 2)
    with pytest.raises(PlanError, match="no drone 7"):
        drone_digest(a, 7)


def test_knots_are_written_one_per_line() -> None:
    text = plan_to_yaml(_plan((1,)))
    assert "- [4.0, 8.0, 0.0, 20.0, 0.0, 4.0]" in text


def test_save_failure_leaves_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "plan.yaml"
    save_plan(_plan((1,)), path)
    before = path.read_text()

    def boom(*_: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("swarmcore.plan.os.replace", boom)
    with pytest.raises(OSError):
        save_plan(_plan((1, 2)), path)
    assert path.read_text() == before
    assert list(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize(
    ("old", "new", "message", "where"),
    [
        ("format_version: 1", "format_version: 9", "format_version 9", ""),
        ("mission_id: test-mission", "mission_id: ''", "at least 1", "mission_id"),
        ("lat_deg: 45.1", "lat_deg: 145.1", "less than or equal", "origin.lat_deg"),
        ("- [4.0, 8.0,", "- [-4.0, 8.0,", "does not increase", "knots"),
        ("- [4.0, 8.0,", "- [4.0, .nan,", "finite", "knots.1.1"),
        ("altitude_band_m: [15.0, 25.0]", "altitude_band_m: [25.0, 15.0]", "band", "drones.1"),
        ("sysid: 2", "sysid: 3", "differs from its sysid", ""),
        ("cruise_speed_m_s: 5.0", "cruise_speed_m_s: 5.0\n  warp: 9", "Extra", "parameters.warp"),
        ("start_m: [-10.0,", "start_m: [[-10.0,", "not valid YAML", ":"),
    ],
)
def test_bad_plan_files_raise_one_line_plan_error(
    tmp_path: Path, old: str, new: str, message: str, where: str
) -> None:
    text = plan_to_yaml(_plan())
    assert old in text
    path = tmp_path / "plan.yaml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(PlanError) as info:
        load_plan(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert message in msg
    assert str(path) in msg
    assert where in msg


def test_a_yaml_list_is_not_a_plan(tmp_path: Path) -> None:
    path = tmp_path / "plan.yaml"
    path.write_text("- just a list\n")
    with pytest.raises(PlanError, match="must be a YAML mapping"):
        load_plan(path)


def test_missing_file_is_a_plan_error(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match="cannot read plan"):
        load_plan(tmp_path / "nope.yaml")


def test_plan_from_yaml_names_the_source() -> None:
    with pytest.raises(PlanError, match="memory"):
        plan_from_yaml("format_version: 1\n", "memory")
