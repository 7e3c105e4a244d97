"""`groundstation report RUN`: the paper's figures and a summary from a run's logs.

Reads `RUN/plan/plan.yaml`, the companions' flight logs `RUN/logs/drone<N>.jsonl`, the stub
vehicles' truth logs `RUN/logs/truth<N>.jsonl` (when present: a real flight has none, and then
the companions' own telemetry stands in) and `RUN/scenario.yaml` (true target positions, when
simulated). Writes `RUN/figures/fig3_trajectories.png`, `fig4_distances.png`, `fig5_controls.png`,
`RUN/summary.json` and `RUN/summary.txt`.

Time: every record carries `wall_s`; the report's mission time is (wall_s - start) x speed-up,
with start the earliest record, so the logs of all drones and vehicles share one axis.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import tempfile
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


def _min_over(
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
def _phase_marks(logs: RunLogs) -> tuple[list[float], list[float]]:
    detect, identify = [], []
    for track in logs.tracks.values():
        for a, _ in track.phase_intervals(DETECT, logs.t_of):
            detect.append(a)
        for a, _ in track.phase_intervals(PHASE3, logs.t_of):
            identify.append(a)
    return sorted(detect), sorted(identify)


def _colors() -> list[str]:
    return [
        "tab:blue",
        "tab:green",
        "tab:orange",
        "tab:red",
        "tab:purple",
        "tab:brown",
        "tab:pink",
        "tab:gray",
        "tab:olive",
        "tab:cyan",
    ]


def draw_figures(logs: RunLogs, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    colors = _colors()
    paths: list[Path] = []
    params = logs.plan.parameters

    # Fig. 3: trajectories, regions, lanes, footprints / view rays, targets.
    fig, ax = plt.subplots(figsize=(12, 4.5))
    half_fov = math.radians(params.camera_fov_deg) / 2.0
    for i, (sysid, drone) in enumerate(sorted(logs.plan.drones.items())):
        c = colors[i % len(colors)]
        for poly in drone.region:
            xs, ys = poly.as_shapely().exterior.xy
            ax.fill(xs, ys, color="0.9", zorder=0)
            ax.plot(xs, ys, color="0.6", lw=0.8, zorder=1)
        knots = np.array([k[1:3] for k in drone.trajectory.knots])
        ax.plot(
            knots[:, 0],
            knots[:, 1],
            "k--",
            lw=0.8,
            zorder=2,
            label="planned patrol" if i == 0 else None,
        )
        track = logs.tracks[sysid]
        if len(track.xyz_m):
            ax.plot(
                track.xyz_m[:, 0],
                track.xyz_m[:, 1],
                color=c,
                lw=1.4,
                zorder=3,
                label=f"UAV #{sysid}",
            )
        last_t = -math.inf
        for tick in track.ticks:
            pose, cam, t = tick.pose, tick.camera, logs.t_of(tick)
            if not pose or not cam or t - last_t < 8.0 or pose[2] < 5.0:
                continue
            last_t = t
            if tick.phase in (DETECT, PHASE3) and cam[1] < -0.05:
                reach = pose[2] / math.tan(-cam[1])  # view ray to the ground
                ax.plot(
                    [pose[0], pose[0] + reach * math.cos(cam[0])],
                    [pose[1], pose[1] + reach * math.sin(cam[0])],
                    color=c,
                    lw=0.5,
                    alpha=0.6,
                    zorder=2,
                )
            else:
                half_m = pose[2] * math.tan(half_fov)
                square = affinity.rotate(
                    box(pose[0] - half_m, pose[1] - half_m, pose[0] + half_m, pose[1] + half_m),
                    cam[0],
                    origin=(pose[0], pose[1]),
                    use_radians=True,
                )
                xs, ys = square.exterior.xy
                ax.fill(xs, ys, color="lightblue", alpha=0.25, zorder=1)
    for target in logs.true_targets:
        ax.plot(target["x_m"], target["y_m"], "g*", ms=14, zorder=5, label="survivor (true)")
    for report in target_reports(logs):
        est = report.get("estimated_m")
        if est:
            ax.plot(est[0], est[1], "rx", ms=9, zorder=6, label="estimate")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=False))
    ax.legend(unique.values(), unique.keys(), loc="upper right", fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title("Fig. 3: trajectories, regions, planned lanes, camera footprints / view rays")
    path = out_dir / "fig3_trajectories.png"
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    paths.append(path)

    # Fig. 4: pairwise distances during Phase 3.
    grid, distances = pair_distances(logs)
    window = logs.phase3_window()
    fig, axes = plt.subplots(
        max(1, len(distances)),
        1,
        figsize=(8, 1.8 * max(1, len(distances))),
        sharex=True,
        squeeze=False,
    )
    for ax, (pair, d) in zip(axes[:, 0], distances.items(), strict=False):
        sel = np.ones_like(grid, dtype=bool)
        if window is not None:
            margin = 0.1 * (window[1] - window[0]) + 5.0
            sel = (grid >= window[0] - margin) & (grid <= window[1] + margin)
        ax.plot(grid[sel], d[sel], color="tab:blue", lw=1.2)
        ax.axhline(params.sigma_ca_m, color="red", lw=1.0, label="sigma_CA")
        if window is not None:
            ax.axvspan(window[0], window[1], color="0.92", zorder=0)
        ax.set_ylabel(f"UAV {pair} [m]", fontsize=8)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("mission time [s]")
    axes[0, 0].set_title("Fig. 4: pairwise distances (Phase 3 shaded)")
    path = out_dir / "fig4_distances.png"
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    paths.append(path)

    # Fig. 5: control inputs per drone with the phase-change instants.
    detect, identify = _phase_marks(logs)
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    names = ["vx [m/s]", "vy [m/s]", "vz [m/s]", "omega [rad/s]"]
    for i, (sysid, track) in enumerate(sorted(logs.tracks.items())):
        rows = [(logs.t_of(t), t.command) for t in track.ticks if t.command]
        if not rows:
            continue
        ts = np.array([r[0] for r in rows])
        u = np.array([r[1] for r in rows])
        for k in range(4):
            axes[k].plot(ts, u[:, k], color=colors[i % len(colors)], lw=0.9, label=f"UAV #{sysid}")
    for ax, name in zip(axes, names, strict=True):
        for t in detect[:1]:
            ax.axvline(t, color="k", lw=1.0)
        for t in identify[:1]:
            ax.axvline(t, color="k", lw=1.0, ls=":")
        ax.set_ylabel(name, fontsize=8)
    axes[0].legend(loc="upper right", fontsize=7)
    axes[0].set_title("Fig. 5: control inputs (solid: Phase 2 start, dotted: Phase 3 start)")
    axes[-1].set_xlabel("mission time [s]")
    path = out_dir / "fig5_controls.png"
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    paths.append(path)
    return paths


# ---------------------------------------------------------------------- the report
def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


MATCH_RADIUS_M = 5.0  # a reported target this close to a true one identifies it


def _error_m(report: dict[str, Any]) -> float:
    """A report's distance to its true target; infinite when it has none (0.0 is a match)."""
    error = report.get("error_m")
    return math.inf if error is None else float(error)


def summarize(logs: RunLogs, run_info: dict[str, Any] | None = None) -> dict[str, Any]:
    info = run_info or {}
    grid, distances = pair_distances(logs)
    window = logs.phase3_window()
    whole = _min_over(grid, distances)
    phase3 = _min_over(grid, distances, window) if window else None
    targets = target_reports(logs)
    covered, covered_by_region = coverage(logs)
    faults = info.get("faults", [])
    killed = {f.get("drone") for f in faults if str(f.get("kind", "")).startswith("kill")}
    finals = final_states(logs)
    bound = separation_bound_m(logs)
    landed_ok = all(
        s.get("landed", s.get("phase") == "landed")
        for d, s in finals.items()
        if int(d) not in killed
    )
    identified = [t for t in targets if t.get("identified_s") is not None]
    matched = {t.get("true_name") for t in identified if _error_m(t) <= MATCH_RADIUS_M}
    true_names = {t.get("name") for t in logs.true_targets}
    flew = [s for s in logs.tracks if s not in killed]
    heights = patrol_heights(logs)
    altitude_m = logs.plan.parameters.altitude_m
    summary: dict[str, Any] = {
        "drones": sorted(logs.tracks),
        "targets": targets,
        "true_targets": logs.true_targets,
        "min_pair_distance_m": {
            "whole_mission": None if whole is None else round(whole, 3),
            "phase3": None if phase3 is None else round(phase3, 3),
            "per_pair": {
                p: (None if not np.isfinite(d).any() else round(float(np.nanmin(d)), 3))
                for p, d in distances.items()
            },
            "source": "stub truth logs"
            if all(t.truth for t in logs.tracks.values())
            else "companion telemetry (no truth log for some drones)",
        },
        "separation_bound_m": round(bound, 3),
        "sigma_ca_m": logs.plan.parameters.sigma_ca_m,
        "phase3_window_s": None if window is None else [round(window[0], 2), round(window[1], 2)],
        "coverage_fraction": round(covered, 4),
        "coverage_by_region": {s: round(f, 4) for s, f in covered_by_region.items()},
        "uncovered_area_m2": round(
            sum(
                (1.0 - covered_by_region[str(s)])
                * unary_union([p.as_shapely() for p in d.region]).area
                for s, d in logs.plan.drones.items()
            ),
            1,
        ),
        "patrol_height_m": {"planned": altitude_m, "source": "stub truth logs (above home)",
                            "by_drone": heights},
        "mission_time_s": round(logs.mission_end_s(), 2),
        "speedup": logs.speedup,
        "final_states": finals,
        "faults": info.get("faults", []),
        "checks": {
            "all_targets_identified": true_names <= matched,
            "no_false_identification": len(matched) == len(identified),
            "all_surviving_drones_finished_their_patrol": all(
                patrol_finished(logs.tracks[s]) for s in flew
            ),
            "all_surviving_drones_landed": landed_ok,
            "separation_above_bound": whole is not None and whole >= bound,
            "patrol_height_within_1_m": all(
                h is None or abs(h[k] - altitude_m) <= HEIGHT_TOLERANCE_M
                for h in heights.values() for k in ("min", "max")
            ),
        },
    }
    summary["success"] = all(summary["checks"].values())
    return summary


def summary_text(summary: dict[str, Any]) -> str:
    lines = [
        f"drones: {summary['drones']}   mission time: {summary['mission_time_s']:.0f} s"
        f"   speed-up: {summary['speedup']:g}"
    ]
    for t in summary["targets"]:
        lines.append(
            f"target {t['target_id']}: by drone {t['detecting_drone']}, detected "
            f"{t['detected_s']} s, confirmed {t['confirmed_s']} s, identified "
            f"{t['identified_s']} s, error {t.get('error_m')} m"
        )
    d = summary["min_pair_distance_m"]
    lines.append(
        f"min pair distance: {d['whole_mission']} m (whole), {d['phase3']} m (Phase 3);"
        f" sigma_CA {summary['sigma_ca_m']} m, bound {summary['separation_bound_m']} m"
    )
    lines.append(
        f"coverage: {100 * summary['coverage_fraction']:.1f} % of the area; by region: "
        + ", ".join(f"{s}: {100 * f:.1f} %" for s, f in summary["coverage_by_region"].items())
        + f"; uncovered {summary['uncovered_area_m2']:.0f} m^2"
    )
    heights = summary["patrol_height_m"]
    lines.append(
        f"patrol height above the launch point (planned {heights['planned']:g} m): "
        + ", ".join(
            f"{sysid}: -" if h is None
            else f"{sysid}: {h['median']:.2f} m ({h['min']:.2f}-{h['max']:.2f})"
            for sysid, h in heights["by_drone"].items()
        )
    )
    for sysid, s in summary["final_states"].items():
        lines.append(f"drone {sysid}: {s}")
    for f in summary["faults"]:
        lines.append(f"fault: {f}")
    lines.append("checks: " + ", ".join(f"{k}={v}" for k, v in summary["checks"].items()))
    lines.append("SUCCESS" if summary["success"] else "NOT ALL CHECKS PASSED")
    return "\n".join(lines) + "\n"


def write_report(run: Path, run_info: dict[str, Any] | None = None) -> dict[str, Any]:
    info = run_info or {}
    logs = RunLogs(run, info.get("speedup"))
    summary = summarize(logs, info)
    summary["figures"] = [str(p.relative_to(run)) for p in draw_figures(logs, run / "figures")]
    _atomic_write(run / "summary.json", json.dumps(summary, indent=1) + "\n")
    text = summary_text(summary)
    _atomic_write(run / "summary.txt", text)
    print(text, end="")
    return summary


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser("report", help="figures and a summary from a run's logs")
    p.add_argument("run", type=Path, help="run directory (plan/, logs/)")
    p.add_argument("--speedup", type=float, help="simulated / wall time (default: from logs)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    summary = write_report(args.run, {"speedup": args.speedup} if args.speedup else None)
    return 0 if summary["success"] else 1
