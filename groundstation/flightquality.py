"""Flight-quality figures of a run: how the recruits approach the ring, how long Phase 3 takes,
how closely each drone tracks its patrol. Pure functions over `RunLogs` (no I/O but reading);
positions are the vehicles' truth (the companions' telemetry when a run has no truth log).

Definitions (mission ENU, horizontal unless said otherwise, mission time in s):

- **Recruit**: a drone whose flight log has a phase change into `identify` from `patrol`
  (the owner enters it from `inspect` and is already on the ring).
- **Approach leg**: from that phase change to the moment the recruit *reaches its ring slot*:
  the first time after which it stays within `SLOT_TOLERANCE_M` of the position it holds when
  the ring is formed (the first `ring formed` event naming every member; without one, the end of
  its `identify` interval).
- **Path ratio**: the horizontal path length over the leg (truth resampled every
  `RESAMPLE_S`) divided by the straight-line distance from its start to its end.
- **Sideways oscillation, peak to peak**: the horizontal positions of the leg, resampled every
  `RESAMPLE_S`, are smoothed by a local quadratic fit over a centred `SMOOTH_WINDOW_S` window
  (Savitzky-Golay: keeps a straight line and a constant-curvature arc exactly, removes
  oscillations of period below about the window); the lateral deviation is the component of
  (position - smoothed position) across the smoothed path's direction of travel, taken where
  the smoothed speed is at least `MIN_SPEED_M_S`, the smoothed path's radius of curvature at
  least `MIN_TURN_RADIUS_M` (a deliberate turn, such as the final one onto the ring slot, is
  not an oscillation and a quadratic fit cuts its corner) and at least half a window from
  either end of the leg; the figure is its max - min.
- **Excursion outside the area**: the largest horizontal distance from the searched area
  (the union of the plan's regions) over the leg; 0 when it never leaves.
- **Phase 3 duration**: the ring-formed time minus the confirmation time (the first CONFIRMED
  alert), both as the report's mission time.
- **Patrol tracking error**: the horizontal distance between the vehicle's truth position at
  a companion tick's time and the plan's reference w(tau) at the tick's patrol time tau, at
  each tick in `patrol` with a TRACK objective; median, 95th percentile and max. A stretch of
  TRACK ticks (after the take-off, after a rejoin from Phase 2 or 3) counts from
  `PATROL_SETTLE_S` after its start and from when the error has come within `CAUGHT_M` (the
  mission's rejoin tolerance) to stay there for `CAUGHT_HOLD_S`: the catching-up before,
  overshoot included, is a *rejoin transient*, reported apart as its largest error
  (`rejoin_max_error_m`). (Heights: `runlogs.patrol_heights`.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.ops import unary_union

from groundstation.runlogs import PATROL_SETTLE_S, PHASE3, DroneTrack, RunLogs

SLOT_TOLERANCE_M = 1.0
RESAMPLE_S = 0.1
SMOOTH_WINDOW_S = 6.0
MIN_SPEED_M_S = 0.5
MIN_TURN_RADIUS_M = 30.0
CAUGHT_M = 2.0
CAUGHT_HOLD_S = 3.0


@dataclass(frozen=True, slots=True)
class ApproachLeg:
    sysid: int
    start_s: float
    end_s: float
    path_m: float
    straight_m: float
    oscillation_pp_m: float
    max_outside_area_m: float

    @property
    def path_ratio(self) -> float:
        return self.path_m / self.straight_m if self.straight_m > 0.0 else math.inf

    def as_dict(self) -> dict[str, float]:
        return {
            "start_s": round(self.start_s, 2),
            "end_s": round(self.end_s, 2),
            "duration_s": round(self.end_s - self.start_s, 2),
            "path_m": round(self.path_m, 2),
            "straight_m": round(self.straight_m, 2),
            "path_ratio": round(self.path_ratio, 3),
            "oscillation_pp_m": round(self.oscillation_pp_m, 3),
            "max_outside_area_m": round(self.max_outside_area_m, 2),
        }


# ---------------------------------------------------------------------- pure geometry
def resample(t_s: np.ndarray, xy_m: np.ndarray, start_s: float, end_s: float,
             step_s: float = RESAMPLE_S) -> tuple[np.ndarray, np.ndarray]:
    """(grid, positions) on a uniform grid over [start_s, end_s] (linear interpolation)."""
    grid = np.arange(start_s, end_s + 0.5 * step_s, step_s)
    pts = np.stack([np.interp(grid, t_s, xy_m[:, k]) for k in range(xy_m.shape[1])], 1)
    return grid, pts


def path_length_m(xy_m: np.ndarray) -> float:
    if len(xy_m) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(xy_m, axis=0), axis=1).sum())


def _savitzky_golay(half: int) -> np.ndarray:
    """Order-2 Savitzky-Golay weights over 2 half + 1 samples: rows give the centre's value,
    first derivative and half the second derivative (per sample)."""
    k = np.arange(-half, half + 1, dtype=float)
    vander = np.stack([np.ones_like(k), k, k * k], 1)
    return np.asarray(np.linalg.pinv(vander))


def _correlate(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    # np.convolve flips the kernel: pass it reversed so each output is a correlation
    return np.convolve(values, weights[::-1], mode="valid")


def lateral_oscillation_pp_m(xy_m: np.ndarray, step_s: float = RESAMPLE_S,
                             window_s: float = SMOOTH_WINDOW_S,
                             min_speed_m_s: float = MIN_SPEED_M_S,
                             min_turn_radius_m: float = MIN_TURN_RADIUS_M) -> float:
    """Peak-to-peak lateral deviation of a uniformly sampled horizontal path about its smoothed
    path (the module docstring defines it). 0 when the path is shorter than one window."""
    half = round(0.5 * window_s / step_s)
    if len(xy_m) < 2 * half + 2:
        return 0.0
    sg = _savitzky_golay(half)
    smooth = np.stack([_correlate(xy_m[:, k], sg[0]) for k in range(2)], 1)
    vel = np.stack([_correlate(xy_m[:, k], sg[1]) for k in range(2)], 1) / step_s
    acc = np.stack([_correlate(xy_m[:, k], sg[2]) for k in range(2)], 1) * (2.0 / step_s**2)
    raw = xy_m[half: len(xy_m) - half]
    speed = np.linalg.norm(vel, axis=1)
    turn = np.abs(vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0])  # curvature x speed^3
    keep = (speed >= min_speed_m_s) & (turn * min_turn_radius_m <= speed**3)
    if not keep.any():
        return 0.0
    tangent = vel[keep] / speed[keep, None]
    dev = raw[keep] - smooth[keep]
    lateral = tangent[:, 0] * dev[:, 1] - tangent[:, 1] * dev[:, 0]
    return float(lateral.max() - lateral.min())


def max_outside_m(xy_m: np.ndarray, area: Any) -> float:
    """The largest distance of the points from the shapely geometry `area` (0 inside)."""
    if not len(xy_m):
        return 0.0
    points = shapely.points(xy_m[:, 0], xy_m[:, 1])
    return float(np.max(shapely.distance(area, points)))


# ---------------------------------------------------------------------- from the logs
def _first_confirmed_s(logs: RunLogs) -> float | None:
    times = [
        logs.t_of(e)
        for track in logs.tracks.values()
        for e in track.events
        if e.what == "alert_out" and isinstance(e.detail, dict)
        and e.detail.get("kind") == "confirmed"
    ]
    return min(times) if times else None


def _recruited_s(logs: RunLogs, track: DroneTrack) -> float | None:
    for e in track.events:
        if e.what == "phase_change" and e.detail == PHASE3 and e.previous == "patrol":
            return logs.t_of(e)
    return None


def ring_formed_s(logs: RunLogs) -> float | None:
    """The first `ring formed` event that names every drone in `identify` at the time (the
    largest ring of the run); None without one."""
    best: tuple[int, float] | None = None
    for track in logs.tracks.values():
        for e in track.events:
            if e.what != "ring" or not isinstance(e.detail, str) or "ring formed" not in e.detail:
                continue
            members = e.detail.count(",") + 1
            t = logs.t_of(e)
            if best is None or members > best[0] or (members == best[0] and t < best[1]):
                best = (members, t)
    return None if best is None else best[1]


def _area(logs: RunLogs) -> Any:
    return unary_union([p.as_shapely() for d in logs.plan.drones.values() for p in d.region])


def approach_legs(logs: RunLogs) -> list[ApproachLeg]:
    """One leg per recruit (see the module docstring)."""
    formed = ring_formed_s(logs)
    area = _area(logs)
    legs: list[ApproachLeg] = []
    for sysid, track in sorted(logs.tracks.items()):
        start = _recruited_s(logs, track)
        if start is None or len(track.t_s) < 2:
            continue
        intervals = [iv for iv in track.phase_intervals(PHASE3, logs.t_of) if iv[1] > start]
        stop = formed if formed is not None and formed > start else None
        if stop is None:
            stop = intervals[0][1] if intervals else float(track.t_s[-1])
        grid, xy = resample(track.t_s, track.xyz_m[:, :2], start, stop)
        if len(grid) < 2:
            continue
        slot = xy[-1]
        away = np.linalg.norm(xy - slot, axis=1) > SLOT_TOLERANCE_M
        reached = int(np.nonzero(away)[0][-1]) + 1 if away.any() else 0
        leg_xy = xy[: reached + 1]
        legs.append(
            ApproachLeg(
                sysid,
                float(grid[0]),
                float(grid[min(reached, len(grid) - 1)]),
                path_length_m(leg_xy),
                float(np.linalg.norm(leg_xy[-1] - leg_xy[0])),
                lateral_oscillation_pp_m(leg_xy),
                max_outside_m(leg_xy, area),
            )
        )
    return legs


def patrol_tracking_errors_m(logs: RunLogs, sysid: int) -> tuple[np.ndarray, float]:
    """Per tracked patrol tick, the horizontal truth-vs-reference error, and the largest error
    of the rejoin transients (module docstring)."""
    track = logs.tracks[sysid]
    if len(track.t_s) < 2:
        return np.zeros(0), 0.0
    trajectory = logs.plan.drones[sysid].trajectory
    stretches: list[list[tuple[float, float]]] = []  # per TRACK stretch: (t, error)
    current: list[tuple[float, float]] | None = None
    for tick in track.ticks:
        if tick.phase != "patrol" or tick.mode != "TRACK" or tick.patrol_t_s is None:
            current = None
            continue
        t = logs.t_of(tick)
        if not track.t_s[0] <= t <= track.t_s[-1]:
            continue
        if current is None:
            current = []
            stretches.append(current)
        (x, y, _, _), _ = trajectory.sample(tick.patrol_t_s)
        px = float(np.interp(t, track.t_s, track.xyz_m[:, 0]))
        py = float(np.interp(t, track.t_s, track.xyz_m[:, 1]))
        current.append((t, math.hypot(px - x, py - y)))
    tracked: list[float] = []
    transient_max = 0.0
    for stretch in stretches:
        caught_at = _caught_index(stretch)
        tracked.extend(error for _, error in stretch[caught_at:])
        transient_max = max([transient_max, *(error for _, error in stretch[:caught_at])])
    return np.array(tracked), transient_max


def _caught_index(stretch: list[tuple[float, float]]) -> int:
    """The first sample, at least PATROL_SETTLE_S into the stretch, from which the error stays
    within CAUGHT_M for CAUGHT_HOLD_S (len(stretch) if never)."""
    start_s = stretch[0][0]
    window: int | None = None
    for i, (t, error) in enumerate(stretch):
        if t < start_s + PATROL_SETTLE_S or error > CAUGHT_M:
            window = None
            continue
        if window is None:
            window = i
        if t - stretch[window][0] >= CAUGHT_HOLD_S:
            return window
    return len(stretch) if window is None else window


def _stats(values: np.ndarray) -> dict[str, float] | None:
    if not len(values):
        return None
    return {
        "median": round(float(np.median(values)), 3),
        "p95": round(float(np.percentile(values, 95)), 3),
        "max": round(float(values.max()), 3),
    }


def flight_quality(logs: RunLogs) -> dict[str, Any]:
    """The `flight_quality` section of the report's summary (informative, not a check)."""
    confirmed = _first_confirmed_s(logs)
    formed = ring_formed_s(logs)
    phase3 = None if confirmed is None or formed is None else round(formed - confirmed, 2)
    tracking: dict[str, dict[str, float] | None] = {}
    rejoin: dict[str, float] = {}
    for sysid in sorted(logs.tracks):
        errors, transient = patrol_tracking_errors_m(logs, sysid)
        tracking[str(sysid)] = _stats(errors)
        rejoin[str(sysid)] = round(transient, 2)
    return {
        "confirmed_s": None if confirmed is None else round(confirmed, 2),
        "ring_formed_s": None if formed is None else round(formed, 2),
        "phase3_duration_s": phase3,
        "approach": {str(leg.sysid): leg.as_dict() for leg in approach_legs(logs)},
        "patrol_tracking_error_m": tracking,
        "rejoin_max_error_m": rejoin,
        "definitions": "groundstation/flightquality.py",
    }


def flight_quality_lines(section: dict[str, Any]) -> list[str]:
    """A few lines for the text summary."""
    lines = [
        f"flight quality: Phase 3 {section['phase3_duration_s']} s (confirmed "
        f"{section['confirmed_s']} s, ring formed {section['ring_formed_s']} s)"
    ]
    for sysid, leg in section["approach"].items():
        lines.append(
            f"  approach of drone {sysid}: {leg['duration_s']:.1f} s, path {leg['path_m']:.1f} m"
            f" = {leg['path_ratio']:.3f} x straight, sideways {leg['oscillation_pp_m']:.2f} m p-p,"
            f" outside the area {leg['max_outside_area_m']:.1f} m"
        )
    errors = section["patrol_tracking_error_m"]
    lines.append(
        "  patrol tracking error (median/p95/max): "
        + ", ".join(
            f"{s}: -" if e is None else f"{s}: {e['median']:.2f}/{e['p95']:.2f}/{e['max']:.2f} m"
            for s, e in errors.items()
        )
        + "; rejoin transients up to "
        + ", ".join(f"{s}: {e:.1f} m" for s, e in section["rejoin_max_error_m"].items())
    )
    return lines
