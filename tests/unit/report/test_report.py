"""`groundstation report`: reading a run's logs (typed records, truth or telemetry, one time
axis) and the summary's checks, on small synthetic runs (no mission flown)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.flightlog import FlightLog
from groundstation.report import summarize, summary_text, write_report
from groundstation.runlogs import RunLogs, patrol_finished, target_reports
from sim_vehicle_stub.truth import TruthLog
from swarmcore.errors import ConfigError
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.logrecords import EndRecord, EventRecord, TickRecord, TruthRecord
from swarmcore.plan import save_plan
from tests.unit.distribution.plans import make_plan

WALL0_S = 1_700_000_000.0
SPEEDUP = 2.0
TARGET = {"name": "target-1", "x_m": 50.0, "y_m": 40.0}


def _truth(
    plane: LocalTangentPlane, sysid: int, t_s: float, x_m: float, landed: bool,
    height_m: float = 20.0,
) -> TruthRecord:
    p = plane.to_geodetic(x_m, 10.0, height_m)
    return TruthRecord(
        time_s=t_s, sysid=sysid, autopilot="px4", lat_deg=p.lat_deg, lon_deg=p.lon_deg,
        alt_m=p.alt_m, north_m=0.0, east_m=0.0, down_m=-height_m, vn_m_s=0.0, ve_m_s=0.0,
        vd_m_s=0.0, yaw_rad=0.0, mode="AUTO.LAND" if landed else "OFFBOARD", armed=not landed,
        landed=landed, ready=True, battery_remaining=0.8, battery_v=16.0, fence_breached=False,
        commands_executed=3, wall_s=WALL0_S + t_s / SPEEDUP,
    )  # fmt: skip


def _alert(kind: str, x_m: float, y_m: float, t_s: float) -> EventRecord:
    detail = {"target_id": "1-1", "kind": kind, "detector": 1, "x_m": x_m, "y_m": y_m}
    return EventRecord(t_s=t_s, what="alert_out", detail=detail, wall_s=WALL0_S + t_s / SPEEDUP)


def make_run(
    tmp_path: Path,
    *,
    estimate_m: tuple[float, float] = (50.0, 40.0),
    truth: bool = True,
    patrol_done: tuple[int, ...] = (1, 2),
    targets: list[dict[str, Any]] | None = None,
    patrol_until_s: float = 5.0,
    height_m: float = 20.0,
) -> Path:
    """Two drones 200 m apart flying east for 20 mission seconds; drone 1 reports a target
    (suspected at 5 s, confirmed at 8 s, identified at 12 s) at `estimate_m`."""
    run = tmp_path / "run"
    plan = make_plan(2)
    (run / "plan").mkdir(parents=True)
    save_plan(plan, run / "plan" / "plan.yaml")
    plane = LocalTangentPlane(plan.origin.to_geopoint())
    true_targets = [TARGET] if targets is None else targets
    (run / "scenario.yaml").write_text(yaml.safe_dump({"targets": true_targets}))
    for sysid in (1, 2):
        x0 = (sysid - 1) * 200.0
        log = FlightLog(run / "logs" / f"drone{sysid}.jsonl")
        truth_log = TruthLog(run / "logs" / f"truth{sysid}.jsonl") if truth else None
        for i in range(41):
            t_s = i * 0.5
            phase = "patrol" if t_s < patrol_until_s else ("inspect" if t_s < 12 else "identify")
            phase = "landed" if t_s >= 19 else phase
            log.append(
                TickRecord(
                    t_s=t_s, phase=phase, pose=[x0 + t_s, 10.0, 20.0, 0.0],
                    command=[1.0, 0.0, 0.0, 0.0], camera=[0.0, -1.5],
                    wall_s=WALL0_S + t_s / SPEEDUP,
                )
            )  # fmt: skip
            if truth_log is not None:
                truth_log.append(
                    _truth(plane, sysid, t_s, x0 + t_s, landed=t_s >= 19, height_m=height_m)
                )
        if sysid == 1:
            for kind, t_s in (("suspected", 5.0), ("confirmed", 8.0), ("identified", 12.0)):
                log.append(_alert(kind, *estimate_m, t_s))
        if sysid in patrol_done:
            log.append(
                EventRecord(
                    t_s=18.0, what="phase_change", detail="return", previous="patrol",
                    reason="patrol finished", wall_s=WALL0_S + 9.0,
                )
            )  # fmt: skip
        log.append(EndRecord(t_s=20.0, reason="landed", wall_s=WALL0_S + 10.0))
        log.close()
        if truth_log is not None:
            truth_log.close()
    return run


def test_logs_are_read_typed_on_one_mission_time_axis(tmp_path: Path) -> None:
    logs = RunLogs(make_run(tmp_path))
    assert logs.speedup == pytest.approx(SPEEDUP)  # from the truth logs
    assert logs.wall0_s == pytest.approx(WALL0_S)
    track = logs.tracks[1]
    assert track.truth and len(track.ticks) == 41 and isinstance(track.end, EndRecord)
    assert track.t_s[-1] == pytest.approx(20.0)
    assert track.xyz_m[-1] == pytest.approx([20.0, 10.0, 20.0], abs=1e-3)
    assert logs.phase3_window() == pytest.approx((12.0, 19.0))  # landed at 19 s
    assert patrol_finished(track)


def test_without_truth_logs_the_companions_telemetry_stands_in(tmp_path: Path) -> None:
    logs = RunLogs(make_run(tmp_path, truth=False), speedup=SPEEDUP)
    track = logs.tracks[2]
    assert not track.truth
    assert track.xyz_m[0] == pytest.approx([200.0, 10.0, 20.0])
    assert summarize(logs)["min_pair_distance_m"]["source"].startswith("companion telemetry")


def test_a_torn_line_and_a_missing_log_are_tolerated(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    with (run / "logs" / "drone1.jsonl").open("a") as f:
        f.write('{"kind":"tick","t_s":21.0,"pha')  # killed mid-line
    (run / "logs" / "truth2.jsonl").unlink()
    logs = RunLogs(run)
    assert len(logs.tracks[1].ticks) == 41
    assert not logs.tracks[2].truth


def test_a_directory_without_a_plan_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a run directory"):
        RunLogs(tmp_path)


def test_target_reports_take_the_first_times_and_the_confirmed_estimate(tmp_path: Path) -> None:
    (report,) = target_reports(RunLogs(make_run(tmp_path, estimate_m=(53.0, 44.0))))
    assert report["detected_s"] == pytest.approx(5.0)
    assert report["confirmed_s"] == pytest.approx(8.0)
    assert report["identified_s"] == pytest.approx(12.0)
    assert report["estimated_m"] == [53.0, 44.0]
    assert report["true_name"] == "target-1" and report["error_m"] == pytest.approx(5.0)


def test_an_exact_estimate_error_0_counts_as_a_match(tmp_path: Path) -> None:
    """issue 11: `(error_m or math.inf)` took an error of 0.000 m for no match at all."""
    summary = summarize(RunLogs(make_run(tmp_path, estimate_m=(50.0, 40.0))))
    assert summary["targets"][0]["error_m"] == 0.0
    assert summary["checks"]["all_targets_identified"]
    assert summary["checks"]["no_false_identification"]
    assert summary["success"], summary["checks"]


def test_an_identification_far_from_every_true_target_is_false(tmp_path: Path) -> None:
    summary = summarize(RunLogs(make_run(tmp_path, estimate_m=(80.0, 40.0))))
    assert summary["targets"][0]["error_m"] == pytest.approx(30.0)
    assert not summary["checks"]["all_targets_identified"]
    assert not summary["checks"]["no_false_identification"]
    assert not summary["success"]


def test_an_identification_without_true_targets_is_false(tmp_path: Path) -> None:
    summary = summarize(RunLogs(make_run(tmp_path, targets=[])))
    assert "error_m" not in summary["targets"][0]
    assert summary["checks"]["all_targets_identified"]  # nothing to find
    assert not summary["checks"]["no_false_identification"]


def test_a_drone_that_did_not_finish_its_patrol_fails_unless_killed(tmp_path: Path) -> None:
    logs = RunLogs(make_run(tmp_path, patrol_done=(1,)))
    assert not summarize(logs)["checks"]["all_surviving_drones_finished_their_patrol"]
    killed = {"faults": [{"kind": "kill-companion", "drone": 2, "at_s": 10.0}]}
    assert summarize(logs, killed)["checks"]["all_surviving_drones_finished_their_patrol"]


def test_final_states_separation_and_the_text(tmp_path: Path) -> None:
    summary = summarize(RunLogs(make_run(tmp_path)))
    final = summary["final_states"]["1"]
    assert final["landed"] and final["phase"] == "landed" and final["companion_end"] == "landed"
    assert summary["min_pair_distance_m"]["whole_mission"] == pytest.approx(200.0, abs=0.01)
    assert summary["checks"]["separation_above_bound"]
    text = summary_text(summary)
    assert "target 1-1: by drone 1" in text and text.endswith("SUCCESS\n")


def test_write_report_writes_the_summary_and_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = make_run(tmp_path)
    summary = write_report(run, {"speedup": SPEEDUP})
    assert json.loads((run / "summary.json").read_text())["success"] == summary["success"]
    assert (run / "summary.txt").read_text() == capsys.readouterr().out
    assert all((run / p).is_file() for p in summary["figures"])
    assert math.isfinite(summary["mission_time_s"])


@pytest.mark.parametrize(("height_m", "ok"), [(20.0, True), (20.9, True), (18.5, False)])
def test_the_patrol_height_above_the_launch_point_is_checked_from_the_truth(
    tmp_path: Path, height_m: float, ok: bool
) -> None:
    run = make_run(tmp_path, patrol_until_s=11.0, height_m=height_m)
    summary = summarize(RunLogs(run))
    heights = summary["patrol_height_m"]["by_drone"]
    assert heights["1"]["median"] == pytest.approx(height_m)
    assert summary["checks"]["patrol_height_within_1_m"] is ok
    assert "patrol height above the launch point (planned 20 m)" in summary_text(summary)
