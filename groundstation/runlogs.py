"""A simulated (or flown) run's logs on one mission-time axis, and the metrics taken from them:
pair distances, coverage, patrol heights, target reports, final states. No I/O but reading.

Time: every record carries `wall_s`; the mission time is (wall_s - start) x speed-up, with start
the earliest record, so the logs of all drones and vehicles share one axis.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from shapely import affinity
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from swarmcore.errors import ConfigError
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.logrecords import (
    EndRecord,
    EventRecord,
    LogRecord,
    TickRecord,
    TruthRecord,
    read_records,
)
from swarmcore.plan import Plan, load_plan

PHASE3 = "identify"
DETECT = "inspect"


@dataclass
class DroneTrack:
    """One drone's logs on the common mission-time axis (seconds)."""

    sysid: int
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # truth (or telemetry)
    xyz_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    height_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # truth: above own home
    truth: bool = False
    ticks: list[TickRecord] = field(default_factory=list)
    events: list[EventRecord] = field(default_factory=list)
    end: EndRecord | None = None
    last_truth: TruthRecord | None = None
    sim_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # truth: the stub's own clock
    flying: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # truth: armed, airborne
    battery_frac: np.ndarray = field(default_factory=lambda: np.zeros(0))  # truth: remaining

    def phase_intervals(
        self, phase: str, t_of: Callable[[LogRecord], float]
    ) -> list[tuple[float, float]]:
        intervals: list[tuple[float, float]] = []
        start: float | None = None
        for tick in self.ticks:
            t = t_of(tick)
            if tick.phase == phase and start is None:
                start = t
            elif tick.phase != phase and start is not None:
                intervals.append((start, t))
                start = None
        if start is not None and self.ticks:
            intervals.append((start, t_of(self.ticks[-1])))
        return intervals


class RunLogs:
    def __init__(self, run: Path, speedup: float | None = None) -> None:
        self.run = run
        plan_path = run / "plan" / "plan.yaml"
        if not plan_path.exists():
            raise ConfigError(f"{run} has no plan/plan.yaml: not a run directory")
        self.plan: Plan = load_plan(plan_path)
        self.plane = LocalTangentPlane(self.plan.origin.to_geopoint())
        logs = run / "logs"
        raw_truth = {
            s: [
                r
                for r in read_records(logs / f"truth{s}.jsonl", "truth")
                if isinstance(r, TruthRecord)
            ]
            for s in self.plan.drones
        }
        raw_flight = {s: read_records(logs / f"drone{s}.jsonl") for s in self.plan.drones}
        firsts: list[LogRecord] = [recs[0] for recs in raw_truth.values() if recs]
        firsts += [recs[0] for recs in raw_flight.values() if recs]
        walls = [r.wall_s for r in firsts]
        self.wall0_s = min(walls) if walls else 0.0
        self.speedup = speedup or self._speedup_from_logs(raw_truth)
        self.tracks: dict[int, DroneTrack] = {}
        for sysid in self.plan.drones:
            self.tracks[sysid] = self._track(sysid, raw_truth[sysid], raw_flight[sysid])
        scenario_path = run / "scenario.yaml"
        self.true_targets: list[dict[str, Any]] = []
        if scenario_path.exists():
            scenario = yaml.safe_load(scenario_path.read_text()) or {}
            self.true_targets = list(scenario.get("targets", []))

    @staticmethod
    def _speedup_from_logs(raw_truth: dict[int, list[TruthRecord]]) -> float:
        for records in raw_truth.values():
            if len(records) > 10:
                dt_wall = records[-1].wall_s - records[0].wall_s
                if dt_wall > 0:
                    return float((records[-1].time_s - records[0].time_s) / dt_wall)
        return 1.0

    def t_of(self, record: LogRecord) -> float:
        return (float(record.wall_s) - self.wall0_s) * self.speedup

    def _track(self, sysid: int, truth: list[TruthRecord], flight: list[LogRecord]) -> DroneTrack:
        track = DroneTrack(sysid)
        track.ticks = [r for r in flight if isinstance(r, TickRecord)]
        track.events = [r for r in flight if isinstance(r, EventRecord)]
        ends = [r for r in flight if isinstance(r, EndRecord)]
        track.end = ends[-1] if ends else None
        if truth:
            track.truth = True
            track.last_truth = truth[-1]
            track.t_s = np.array([self.t_of(r) for r in truth])
            track.xyz_m = np.array(
                [self.plane.to_enu(GeoPoint(r.lat_deg, r.lon_deg, r.alt_m)) for r in truth]
            )
            track.height_m = np.array([-r.down_m for r in truth])
            track.sim_s = np.array([r.time_s for r in truth])
            track.flying = np.array([r.armed and not r.landed for r in truth])
            track.battery_frac = np.array([r.battery_remaining for r in truth])
        else:  # no truth: the companion's telemetry
            posed = [r for r in track.ticks if r.pose]
            track.t_s = np.array([self.t_of(r) for r in posed])
            track.xyz_m = np.array([(r.pose or [])[:3] for r in posed]).reshape(-1, 3)
        return track

    def mission_end_s(self) -> float:
        ends = [float(t.t_s[-1]) for t in self.tracks.values() if len(t.t_s)]
        return max(ends) if ends else 0.0

    def phase3_window(self) -> tuple[float, float] | None:
        intervals = [
            iv for t in self.tracks.values() for iv in t.phase_intervals(PHASE3, self.t_of)
        ]
        if not intervals:
            return None
        return (min(a for a, _ in intervals), max(b for _, b in intervals))


# ---------------------------------------------------------------------- metrics
def pair_distances(logs: RunLogs, step_s: float = 0.2) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Pairwise distances on a common grid, while both drones have data."""
    end_s = logs.mission_end_s()
    grid = np.arange(0.0, end_s + step_s, step_s)
    out: dict[str, np.ndarray] = {}
    for a, b in itertools.combinations(sorted(logs.tracks), 2):
        ta, tb = logs.tracks[a], logs.tracks[b]
        if len(ta.t_s) < 2 or len(tb.t_s) < 2:
            continue
        lo = max(ta.t_s[0], tb.t_s[0])
        hi = min(ta.t_s[-1], tb.t_s[-1])
        d = np.full(grid.shape, np.nan)
        mask = (grid >= lo) & (grid <= hi)
        if mask.any():
            pa = np.stack([np.interp(grid[mask], ta.t_s, ta.xyz_m[:, k]) for k in range(3)], 1)
            pb = np.stack([np.interp(grid[mask], tb.t_s, tb.xyz_m[:, k]) for k in range(3)], 1)
            d[mask] = np.linalg.norm(pa - pb, axis=1)
        out[f"{a}-{b}"] = d
    return grid, out


def min_over(
    grid: np.ndarray, distances: dict[str, np.ndarray], window: tuple[float, float] | None = None
) -> float | None:
    values = []
    for d in distances.values():
        sel = d if window is None else d[(grid >= window[0]) & (grid <= window[1])]
        sel = sel[np.isfinite(sel)]
        if sel.size:
            values.append(float(sel.min()))
    return min(values) if values else None


def coverage(logs: RunLogs) -> tuple[float, dict[str, float]]:
    """Share of the area, and of each drone's region, inside the camera footprint along the
    flown paths (a nadir-equivalent square 2 h tan(fov/2), turned with the camera's yaw,
    sampled every 0.5 s of mission time, Phases 1-3, whichever drone saw it)."""
    params = logs.plan.parameters
    regions = {
        str(s): unary_union([p.as_shapely() for p in d.region]) for s, d in logs.plan.drones.items()
    }
    area = unary_union(list(regions.values()))
    half_fov = math.radians(params.camera_fov_deg) / 2.0
    shapes: list[Polygon] = []
    for track in logs.tracks.values():
        last_t = -math.inf
        for tick in track.ticks:
            t = logs.t_of(tick)
            pose = tick.pose
            if not pose or tick.phase not in ("patrol", DETECT, PHASE3) or t - last_t < 0.5:
                continue
            last_t = t
            half_m = max(0.0, pose[2]) * math.tan(half_fov)
            if half_m <= 0.0:
                continue
            square = box(pose[0] - half_m, pose[1] - half_m, pose[0] + half_m, pose[1] + half_m)
            yaw = (tick.camera or [pose[3]])[0]
            shapes.append(affinity.rotate(square, yaw, origin=(pose[0], pose[1]), use_radians=True))
    if not shapes or area.area <= 0:
        return 0.0, dict.fromkeys(regions, 0.0)
    seen = unary_union(shapes)
    per_region = {s: float(seen.intersection(r).area / r.area) for s, r in regions.items()}
    return float(seen.intersection(area).area / area.area), per_region


PATROL_SETTLE_S = 5.0  # mission seconds after entering patrol (the end of the climb, a rejoin)
HEIGHT_TOLERANCE_M = 1.0


def patrol_heights(logs: RunLogs) -> dict[str, dict[str, float] | None]:
    """Per drone, its height above its own launch point while patrolling, from the truth log
    (the vehicle's own -down_m about its home): median, min and max (None without truth)."""
    out: dict[str, dict[str, float] | None] = {}
    for sysid, track in logs.tracks.items():
        if not track.truth or not len(track.t_s):
            out[str(sysid)] = None
            continue
        keep = np.zeros(len(track.t_s), dtype=bool)
        for start, end in track.phase_intervals("patrol", logs.t_of):
            keep |= (track.t_s >= start + PATROL_SETTLE_S) & (track.t_s <= end)
        heights = track.height_m[keep]
        out[str(sysid)] = None if not len(heights) else {
            "median": round(float(np.median(heights)), 3),
            "min": round(float(heights.min()), 3),
            "max": round(float(heights.max()), 3),
        }
    return out


def target_reports(logs: RunLogs) -> list[dict[str, Any]]:
    """Targets as the swarm reported them (alerts), matched to the true ones by distance."""
    by_id: dict[str, dict[str, Any]] = {}
    for track in logs.tracks.values():
        for event in track.events:
            if event.what != "alert_out" or not isinstance(event.detail, dict):
                continue
            alert = event.detail
            entry = by_id.setdefault(
                alert["target_id"],
                {
                    "target_id": alert["target_id"],
                    "detecting_drone": alert.get("detector"),
                    "suspected_s": None,
                    "confirmed_s": None,
                    "identified_s": None,
                    "dismissed_s": None,
                    "estimated_m": None,
                },
            )
            key = f"{alert['kind']}_s"
            t = round(logs.t_of(event), 2)
            if key in entry and (entry[key] is None or t < entry[key]):
                entry[key] = t
            if alert["kind"] in ("confirmed", "identified") or entry["estimated_m"] is None:
                entry["estimated_m"] = [round(alert["x_m"], 3), round(alert["y_m"], 3)]
    reports = sorted(by_id.values(), key=lambda e: e["suspected_s"] or math.inf)
    for entry in reports:
        est = entry["estimated_m"]
        best = min(
            logs.true_targets,
            default=None,
            key=lambda t: math.hypot(t["x_m"] - est[0], t["y_m"] - est[1]),
        )
        if best is not None:
            entry["true_name"] = best.get("name")
            entry["true_m"] = [best["x_m"], best["y_m"]]
            entry["error_m"] = round(math.hypot(best["x_m"] - est[0], best["y_m"] - est[1]), 3)
        entry["detected_s"] = entry.pop("suspected_s")
    return reports


def patrol_finished(track: DroneTrack) -> bool:
    """The drone's flight log says it went home because its patrol was done."""
    return any(e.what == "phase_change" and e.reason == "patrol finished" for e in track.events)


def separation_bound_m(logs: RunLogs) -> float:
    """The controller's stated pair-separation bound (docs/controller.md): sigma_CA - ramp
    - 2 v (tau + 2 dt) with ramp 1.5 m, tau 0.3 s, dt 0.05 s, v the cruise speed."""
    p = logs.plan.parameters
    return p.sigma_ca_m - 1.5 - 2.0 * p.cruise_speed_m_s * (0.3 + 2 * 0.05)


def energy_use(logs: RunLogs) -> dict[str, Any]:
    """Per drone, what the plan's energy model said (`DronePlan.energy`) beside what the stub's
    battery shows in the truth log: the time flown (armed and airborne, simulated seconds), the
    charge used (the sum of the drops in remaining charge while flying, so a swap in between
    adds up, times the plan's capacity) and the mean currents of both."""
    capacity_mah = logs.plan.vehicle.capacity_mah if logs.plan.vehicle else None
    out: dict[str, Any] = {}
    for sysid, track in logs.tracks.items():
        planned = logs.plan.drones[sysid].energy if sysid in logs.plan.drones else None
        row: dict[str, Any] = {"planned": None, "flown": None}
        if planned is not None:
            planned_s = planned.flight_time_s + planned.event_time_s
            row["planned"] = {
                "flight_time_s": planned.flight_time_s,
                "event_time_s": planned.event_time_s,
                "charge_mah": round(planned.charge_mah, 1),
                "battery_share": planned.battery_share,
                "fits": planned.fits,
                "mean_current_a": round(planned.charge_mah * 3.6 / planned_s, 2)
                if planned_s > 0 else None,
            }
        if track.truth and len(track.sim_s) > 1 and capacity_mah:
            both = track.flying[1:] & track.flying[:-1]
            flown_s = float(np.sum(np.diff(track.sim_s)[both]))
            drops = np.clip(track.battery_frac[:-1] - track.battery_frac[1:], 0.0, None)
            used_mah = float(np.sum(drops[both])) * capacity_mah
            row["flown"] = {
                "flight_time_s": round(flown_s, 1),
                "charge_mah": round(used_mah, 1),
                "battery_share": round(used_mah / capacity_mah, 4),
                "mean_current_a": round(used_mah * 3.6 / flown_s, 2) if flown_s > 0 else None,
            }
        out[str(sysid)] = row
    return out


def final_states(logs: RunLogs) -> dict[str, Any]:
    states: dict[str, Any] = {}
    for sysid, track in logs.tracks.items():
        state: dict[str, Any] = {
            "phase": track.ticks[-1].phase if track.ticks else None,
            "companion_end": track.end.reason if track.end else "no end record (killed?)",
        }
        if track.last_truth is not None:
            t = track.last_truth
            state.update(
                {
                    "mode": t.mode,
                    "armed": t.armed,
                    "landed": t.landed,
                    "battery": t.battery_remaining,
                }
            )
        if len(track.xyz_m):
            state["position_m"] = [round(float(v), 2) for v in track.xyz_m[-1]]
        states[str(sysid)] = state
    return states


# ---------------------------------------------------------------------- figures
