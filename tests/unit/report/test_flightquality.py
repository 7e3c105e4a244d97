"""Flight-quality figures (`groundstation.flightquality`) on synthetic paths and a synthetic run
whose answers are known: the approach's path ratio and excursion, the sideways oscillation,
the Phase 3 duration and the patrol tracking error."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import box

from companion.flightlog import FlightLog
from groundstation import flightquality as fq
from groundstation.report import summarize, summary_text
from groundstation.runlogs import RunLogs
from sim_vehicle_stub.truth import TruthLog
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.logrecords import EventRecord, TickRecord, TruthRecord
from swarmcore.plan import save_plan
from tests.unit.distribution.plans import make_plan

WALL0_S = 1_700_000_000.0
STEP_S = 0.1


def _line(length_s: float, speed_m_s: float = 5.0) -> np.ndarray:
    t = np.arange(0.0, length_s, STEP_S)
    return np.stack([speed_m_s * t, np.zeros_like(t)], 1)


def test_a_straight_line_and_a_wide_arc_do_not_oscillate() -> None:
    assert fq.lateral_oscillation_pp_m(_line(40.0)) < 1e-6
    t = np.arange(0.0, 40.0, STEP_S)
    radius_m, speed_m_s = 60.0, 5.0
    arc = np.stack([radius_m * np.sin(speed_m_s * t / radius_m),
                    radius_m * (1.0 - np.cos(speed_m_s * t / radius_m))], 1)
    assert fq.lateral_oscillation_pp_m(arc) < 0.02


@pytest.mark.parametrize("period_s", [2.0, 3.6])
def test_a_sideways_sine_gives_its_peak_to_peak(period_s: float) -> None:
    path = _line(60.0)
    t = np.arange(len(path)) * STEP_S
    path[:, 1] = 0.8 * np.sin(2.0 * math.pi * t / period_s)  # 1.6 m peak to peak
    assert fq.lateral_oscillation_pp_m(path) == pytest.approx(1.6, rel=0.12)


def test_hovering_is_not_an_oscillation() -> None:
    still = np.tile([[3.0, 4.0]], (200, 1)) + 0.01 * np.sin(np.arange(200))[:, None]
    assert fq.lateral_oscillation_pp_m(still) == 0.0


def test_path_length_and_distance_outside_an_area() -> None:
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 14.0]])
    assert fq.path_length_m(pts) == pytest.approx(15.0)
    assert fq.max_outside_m(pts, box(0.0, 0.0, 10.0, 10.0)) == pytest.approx(4.0)
    assert fq.max_outside_m(pts[:2], box(0.0, 0.0, 10.0, 10.0)) == 0.0


# ---------------------------------------------------------------------- a synthetic run
def _truth(plane: LocalTangentPlane, sysid: int, t_s: float, x_m: float, y_m: float) -> TruthRecord:
    p = plane.to_geodetic(x_m, y_m, 20.0)
    return TruthRecord(
        time_s=t_s, sysid=sysid, autopilot="px4", lat_deg=p.lat_deg, lon_deg=p.lon_deg,
        alt_m=p.alt_m, north_m=0.0, east_m=0.0, down_m=-20.0, vn_m_s=0.0, ve_m_s=0.0,
        vd_m_s=0.0, yaw_rad=0.0, mode="OFFBOARD", armed=True, landed=False, ready=True,
        battery_remaining=0.8, battery_v=16.0, fence_breached=False, commands_executed=3,
        wall_s=WALL0_S + t_s,
    )  # fmt: skip


DETOUR = ((300.0, 50.0), (200.0, 110.0), (100.0, 50.0))  # 10 m north of the area at its top
# (the recruit flies it at SPEED_M_S from RECRUITED_S and reaches the end before FORMED_S)
SPEED_M_S = 5.0
RECRUITED_S, CONFIRMED_S, FORMED_S, END_S = 21.0, 20.0, 80.0, 90.0
OFFSET_M = 0.5  # drone 1 patrols this far north of its reference ...
CATCH_UP_S, CATCH_UP_M = 8.0, 6.0  # ... after catching up from this far behind it


def _recruit_xy(t_s: float) -> tuple[float, float]:
    if t_s <= RECRUITED_S:
        return DETOUR[0]
    s = (t_s - RECRUITED_S) * SPEED_M_S
    for (ax, ay), (bx, by) in itertools.pairwise(DETOUR):
        seg = math.hypot(bx - ax, by - ay)
        if s <= seg:
            return ax + (bx - ax) * s / seg, ay + (by - ay) * s / seg
        s -= seg
    return DETOUR[-1]


def make_run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    plan = make_plan(2)
    (run / "plan").mkdir(parents=True)
    save_plan(plan, run / "plan" / "plan.yaml")
    plane = LocalTangentPlane(plan.origin.to_geopoint())
    trajectory = plan.drones[1].trajectory
    for sysid in (1, 2):
        log = FlightLog(run / "logs" / f"drone{sysid}.jsonl")
        truth = TruthLog(run / "logs" / f"truth{sysid}.jsonl")
        for i in range(int(END_S / STEP_S) + 1):
            t_s = i * STEP_S
            wall = WALL0_S + t_s
            if sysid == 1:
                (x, y, _, _), _ = trajectory.sample(t_s)
                y += OFFSET_M if t_s >= CATCH_UP_S else CATCH_UP_M
                phase = "patrol" if t_s < CONFIRMED_S else "identify"
                mode = "TRACK" if phase == "patrol" else "RING"
            else:
                x, y = _recruit_xy(t_s)
                phase = "patrol" if t_s < RECRUITED_S else "identify"
                mode = "TRACK" if phase == "patrol" else "GOTO"
            log.append(TickRecord(t_s=t_s, phase=phase, patrol_t_s=t_s, pose=[x, y, 20.0, 0.0],
                                  mode=mode, wall_s=wall))
            truth.append(_truth(plane, sysid, t_s, x, y))
        if sysid == 1:
            detail = {"target_id": "1-1", "kind": "confirmed", "detector": 1, "x_m": 95.0,
                      "y_m": 50.0}
            log.append(EventRecord(t_s=CONFIRMED_S, what="alert_out", detail=detail,
                                   wall_s=WALL0_S + CONFIRMED_S))
            log.append(EventRecord(t_s=FORMED_S, what="ring", detail="1-1: ring formed with [1]",
                                   wall_s=WALL0_S + CONFIRMED_S))
        else:
            log.append(EventRecord(t_s=RECRUITED_S, what="phase_change", detail="identify",
                                   previous="patrol", reason="recruited for 1-1",
                                   wall_s=WALL0_S + RECRUITED_S))
            log.append(EventRecord(t_s=FORMED_S, what="ring",
                                   detail="1-1: ring formed with [1, 2]",
                                   wall_s=WALL0_S + FORMED_S))
        log.close()
        truth.close()
    return run


def test_the_approach_leg_of_a_recruit(tmp_path: Path) -> None:
    logs = RunLogs(make_run(tmp_path), speedup=1.0)
    (leg,) = fq.approach_legs(logs)
    detour_m = 2.0 * math.hypot(100.0, 60.0)
    assert leg.sysid == 2
    assert leg.start_s == pytest.approx(RECRUITED_S, abs=0.15)
    # the slot is reached when the drone comes within SLOT_TOLERANCE_M of it, and stays
    arrive_s = RECRUITED_S + (detour_m - fq.SLOT_TOLERANCE_M) / SPEED_M_S
    assert leg.end_s == pytest.approx(arrive_s, abs=0.15)
    assert leg.straight_m == pytest.approx(200.0 - fq.SLOT_TOLERANCE_M, abs=0.6)
    assert leg.path_ratio == pytest.approx(detour_m / 200.0, rel=0.01)
    assert leg.max_outside_area_m == pytest.approx(10.0, abs=0.1)
    # two straight legs and one 62 deg corner: the corner leaks a little into the figure
    assert leg.oscillation_pp_m < 0.4


def test_phase3_and_the_patrol_tracking_error_in_the_summary(tmp_path: Path) -> None:
    logs = RunLogs(make_run(tmp_path), speedup=1.0)
    section = fq.flight_quality(logs)
    assert section["ring_formed_s"] == pytest.approx(FORMED_S, abs=0.01)  # the 2-member event
    assert section["phase3_duration_s"] == pytest.approx(FORMED_S - CONFIRMED_S, abs=0.01)
    errors = section["patrol_tracking_error_m"]
    assert errors["1"]["median"] == pytest.approx(OFFSET_M, abs=0.01)
    assert errors["1"]["p95"] == pytest.approx(OFFSET_M, abs=0.01)
    assert errors["1"]["max"] == pytest.approx(OFFSET_M, abs=0.01)  # the catch-up is apart:
    assert section["rejoin_max_error_m"]["1"] == pytest.approx(CATCH_UP_M, abs=0.01)
    summary = summarize(logs)
    assert summary["flight_quality"] == section
    assert "flight_quality" not in summary["checks"]
    text = summary_text(summary)
    assert "Phase 3 60.0 s" in text and "approach of drone 2" in text


def test_numpy_and_shapely_agree_on_the_outside_distance() -> None:
    area = box(0.0, 0.0, 400.0, 100.0)
    pts = np.array([[-5.0, 50.0], [200.0, 130.0]])
    assert fq.max_outside_m(pts, area) == pytest.approx(
        max(shapely.distance(area, shapely.points(pts))), abs=1e-9)
