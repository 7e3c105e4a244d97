"""The paper's figures (Figs. 3-5) from a run's logs (`groundstation.runlogs`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from shapely import affinity
from shapely.geometry import box

from groundstation.runlogs import DETECT, PHASE3, RunLogs, pair_distances, target_reports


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
