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


def test_shifted_raises_every_knot_and_keeps_the_derivative() -> None:
    traj = Trajectory(knots=DOC_KNOTS)
    up = traj.shifted(487.6)
    assert [k[3] for k in up.knots] == pytest.approx([20.0 + 487.6] * len(DOC_KNOTS))
    assert [(k[0], k[1], k[2], k[4], k[5]) for k in up.knots] == [
        (k[0], k[1], k[2], k[4], k[5]) for k in DOC_KNOTS
    ]
    for t in (-1.0, 2.0, 12.0, 15.5, 20.0, 30.0):
        (p0, r0), (p1, r1) = traj.sample(t), up.sample(t)
        assert p1 == pytest.approx((p0[0], p0[1], p0[2] + 487.6, p0[3]))
        assert r1 == pytest.approx(r0)
    assert traj.shifted(-15.0).sample(12.0)[0][2] == pytest.approx(5.0)
    assert traj.shifted(0.0) == traj
    with pytest.raises(PlanError, match="cannot shift"):
        traj.shifted(math.nan)


def _with_keep_in(plan: Plan, ring: list[tuple[float, float]]) -> Plan:
    return plan.model_copy(update={"keep_in": PolygonENU(exterior=ring)})


def test_keep_in_helpers_say_inside_or_outside_and_how_far() -> None:
    plan = _with_keep_in(
        _plan(), [(-100.0, -100.0), (300.0, -100.0), (300.0, 200.0), (-100.0, 200.0)]
    )
    assert plan.keep_in_polygon() == plan.keep_in
    assert plan.in_keep_in(0.0, 0.0) and plan.keep_in_clearance_m(0.0, 0.0) == pytest.approx(100.0)
    assert plan.in_keep_in(300.0, 50.0)  # on the edge: inside
    assert not plan.in_keep_in(341.5, 50.0)
    assert plan.keep_in_clearance_m(341.5, 50.0) == pytest.approx(-41.5)


def test_keep_in_round_trips_and_must_be_a_simple_polygon(tmp_path: Path) -> None:
    plan = _with_keep_in(_plan(), [(-100.0, -100.0), (300.0, -100.0), (300.0, 200.0)])
    path = tmp_path / "plan.yaml"
    save_plan(plan, path)
    assert load_plan(path) == plan
    text = path.read_text()
    assert "keep_in:" in text
    hole = "  - [300.0, 200.0]\n  holes:\n  - [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]\n"
    path.write_text(text.replace("  - [300.0, 200.0]\n  holes: []\n", hole, 1))
    with pytest.raises(PlanError, match="keep_in must be a polygon without holes"):
        load_plan(path)
    bow_tie = [(0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0)]
    with pytest.raises(ValueError, match="not a valid simple polygon"):
        Plan.model_validate({**plan.model_dump(), "keep_in": {"exterior": bow_tie}})


def test_home_offset_is_the_home_above_the_plans_ground_within_the_tolerance() -> None:
    plan = _plan()  # origin.alt_m 250 m, tolerance 25 m by default
    assert plan.home_offset_m(250.0) == 0.0
    assert plan.home_offset_m(265.0) == pytest.approx(15.0)
    assert plan.home_offset_m(226.0) == pytest.approx(-24.0)
    with pytest.raises(PlanError) as info:
        plan.home_offset_m(488.0)
    msg = str(info.value)
    assert "\n" not in msg
    assert "home at 488.0 m above sea level is 238.0 m above the plan's ground (250.0 m" in msg
    with pytest.raises(PlanError, match="below"):
        plan.home_offset_m(0.0)
    with pytest.raises(PlanError, match="not a number"):
        plan.home_offset_m(math.nan)


def test_patrol_window_must_lie_inside_the_trajectory() -> None:
    drone = _plan().drone(1)
    assert drone.model_validate({**drone.model_dump(), "patrol_window_s": (4.0, 14.0)})
    with pytest.raises(ValueError, match="patrol window"):
        drone.model_validate({**drone.model_dump(), "patrol_window_s": (4.0, 99.0)})


V1_PLAN = Path(__file__).parent / "data" / "plan_v1_46b77ee.yaml"


def test_a_version_1_plan_written_before_launch_points_still_loads() -> None:
    """plan_v1_46b77ee.yaml: `groundstation plan` at commit 46b77ee (before the datum, launch
    points and keep-in), the paper's area, three start points 50 m south of it."""
    text = V1_PLAN.read_text()
    assert "keep_in" not in text and "altitude_reference" not in text
    plan = load_plan(V1_PLAN)
    assert plan.format_version == 1 and sorted(plan.drones) == [1, 2, 3]
    assert plan.origin.alt_m == 0.0  # sea level: the companion refuses a real site's home
    assert plan.parameters.altitude_reference == "launch"
    assert plan.parameters.home_alt_tolerance_m == 25.0
    with pytest.raises(PlanError, match="re-plan"):
        plan.home_offset_m(488.0)
    assert plan.keep_in is None
    # The former companion hull: regions and start points, widened by 20 m.
    for drone in plan.drones.values():
        assert drone.patrol_window_s is None
        assert drone.metrics is not None and drone.metrics.return_length_m == 0.0
        assert plan.keep_in_clearance_m(*drone.start_m) >= 19.9
        for knot in drone.trajectory.knots:
            assert plan.in_keep_in(knot[1], knot[2])
    assert not plan.in_keep_in(0.0, -200.0)
    shifted = plan.drone(1).trajectory.shifted(10.0)
    assert {k[3] for k in shifted.knots} == {30.0}
    assert plan_digest(load_plan(V1_PLAN)) == plan_digest(plan)
