"""`groundstation report RUN`: the paper's figures and a summary from a run's logs.

Reads `RUN/plan/plan.yaml`, the companions' flight logs `RUN/logs/drone<N>.jsonl`, the stub
vehicles' truth logs `RUN/logs/truth<N>.jsonl` (when present: a real flight has none, and then
the companions' own telemetry stands in) and `RUN/scenario.yaml` (true target positions, when
simulated). Writes `RUN/figures/fig3_trajectories.png`, `fig4_distances.png`, `fig5_controls.png`,
`RUN/summary.json` and `RUN/summary.txt`; with `--html`, also `RUN/report.html`
(`groundstation.web.htmlreport`: the summary, the figures and the replayable trajectories).

Time: every record carries `wall_s`; the report's mission time is (wall_s - start) x speed-up,
with start the earliest record, so the logs of all drones and vehicles share one axis.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from shapely.ops import unary_union

from groundstation.figures import draw_figures
from groundstation.flightquality import flight_quality, flight_quality_lines
from groundstation.runlogs import (
    HEIGHT_TOLERANCE_M,
    RunLogs,
    coverage,
    energy_use,
    final_states,
    min_over,
    pair_distances,
    patrol_finished,
    patrol_heights,
    separation_bound_m,
    target_reports,
)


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
    whole = min_over(grid, distances)
    phase3 = min_over(grid, distances, window) if window else None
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
        "flight_quality": flight_quality(logs),  # informative figures, not part of the checks
        "energy": energy_use(logs),  # planned beside flown; informative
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
    if "flight_quality" in summary:
        lines.extend(flight_quality_lines(summary["flight_quality"]))
    for sysid, e in summary.get("energy", {}).items():
        plan, flown = e["planned"], e["flown"]
        if plan is None or flown is None:
            continue
        lines.append(
            f"energy, drone {sysid}: planned {plan['battery_share']:.0%} of the pack "
            f"({(plan['flight_time_s'] + plan['event_time_s']) / 60:.1f} min with a target "
            f"allowance, {plan['mean_current_a']} A), flown {flown['battery_share']:.0%} "
            f"({flown['flight_time_s'] / 60:.1f} min, {flown['mean_current_a']} A)"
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
    p.add_argument("--html", action="store_true",
                   help="also RUN/report.html: one self-contained page, the summary, the "
                   "figures and the trajectories replayable on the live map")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    summary = write_report(args.run, {"speedup": args.speedup} if args.speedup else None)
    if args.html:
        from groundstation.web.htmlreport import write_html

        print(f"report: {write_html(args.run, summary, args.speedup)}")
    return 0 if summary["success"] else 1
