"""Time per controller step vs the number of neighbours, against a plain numpy.linalg.pinv build.

    .venv/bin/python bench/bench_controller.py [--repeat N] [--markdown]

Both builds compute the same control law for the same snapshot (TRACK mode, a patrol reference,
one neighbour 7 m away inside sigma_CA, the others scattered over a 400 m x 400 m area): the
plain build converts the neighbours to an array, takes every distance with numpy, and composes
the stack with numpy.linalg.pinv and projectors I - pinv(J_A) J_A of the stacked Jacobians, with
the same priority-keeping saturation. The script checks that the two give the same command
before timing them. "Paper case" = 3 drones, i.e. 2 neighbours, one inside sigma_CA.
"""

from __future__ import annotations

import argparse
import gc
import math
import random
import statistics
import time
from collections.abc import Callable

import numpy as np

from companion.control import (
    Controller,
    ControllerParams,
    Neighbour,
    Objective,
    OwnState,
    Reference,
    Snapshot,
)
from companion.control.tasks.base import smoothstep, tie_break_direction_rad
from companion.motion import VelocityEnvelope


def snapshot(n_neighbours: int, seed: int = 1) -> Snapshot:
    rng = random.Random(seed)
    own = OwnState(100.0, 40.0, 20.0, 0.1, 4.8, 0.2, 0.0)
    neighbours = []
    if n_neighbours:
        neighbours.append(Neighbour(2, 106.0, 43.6, 20.0, -3.0, 0.5, 0.0))  # 7 m away
    for i in range(n_neighbours - 1):
        neighbours.append(
            Neighbour(
                3 + i,
                rng.uniform(-100.0, 300.0),
                rng.uniform(-160.0, 240.0),
                rng.uniform(15.0, 25.0),
                rng.uniform(-5.0, 5.0),
                rng.uniform(-5.0, 5.0),
                0.0,
            )
        )
    if n_neighbours == 2:  # the paper's case: the third drone is outside sigma_CA
        neighbours[1] = Neighbour(3, 140.0, 80.0, 20.0, 0.0, -4.0, 0.0)
    ref = Reference(101.0, 40.5, 20.0, 5.0, 0.0, 0.0)
    return Snapshot(12.5, 1, own, Objective.track(ref), tuple(neighbours), None, VelocityEnvelope())


def plain_step(snap: Snapshot, params: ControllerParams) -> np.ndarray:
    """The same law, written the plain way: numpy arrays and numpy.linalg.pinv throughout."""
    own = snap.own
    p = np.array([own.x_m, own.y_m, own.z_m, own.yaw_rad])
    jacobians: list[np.ndarray] = []
    rates: list[np.ndarray] = []
    activations: list[float] = []
    if snap.neighbours:
        nb = np.array(
            [
                [n.x_m, n.y_m, n.z_m, n.vx_m_s, n.vy_m_s, n.vz_m_s, n.drone_id]
                for n in snap.neighbours
            ]
        )
        diff = p[:3] - nb[:, :3]
        dist = np.linalg.norm(diff, axis=1)
        close = np.flatnonzero(dist < params.sigma_ca_m)
        close = close[np.argsort(dist[close], kind="stable")]
        side = np.zeros(2)
        top = 0.0
        for k in close:
            if dist[k] > 1e-6:
                r = diff[k] / dist[k]
            else:
                theta = tie_break_direction_rad(snap.drone_id, int(nb[k, 6]))
                sign = 1.0 if snap.drone_id < nb[k, 6] else -1.0
                r = sign * np.array([math.cos(theta), math.sin(theta), 0.0])
            a = smoothstep((params.sigma_ca_m - dist[k]) / params.ca_ramp_m)
            closing = max(float(r @ nb[k, 3:6]), 0.0)
            jacobians.append(np.append(r, 0.0)[None, :])
            rates.append(np.array([closing + params.k_ca_1_s * (params.sigma_ca_m - dist[k])]))
            activations.append(a)
            side += a * np.array([-r[1], r[0]])
            top = max(top, a)
        if len(close) and np.linalg.norm(side) > 1e-6:
            t = side / np.linalg.norm(side)
            jacobians.append(np.array([[t[0], t[1], 0.0, 0.0]]))
            rates.append(np.array([params.yield_speed_m_s]))
            activations.append(top)
    ref = snap.objective.reference
    assert ref is not None
    w = np.array([ref.x_m, ref.y_m, ref.z_m])
    w_dot = np.array([ref.vx_m_s, ref.vy_m_s, ref.vz_m_s])
    jacobians.append(np.hstack([np.eye(3), np.zeros((3, 1))]))
    rates.append(w_dot + params.k_position_1_s * (w - p[:3]))
    activations.append(1.0)
    yaw_d = math.atan2(ref.vy_m_s, ref.vx_m_s)
    jacobians.append(np.array([[0.0, 0.0, 0.0, 1.0]]))
    rates.append(np.array([params.k_yaw_1_s * math.remainder(yaw_d - own.yaw_rad, 2 * math.pi)]))
    activations.append(1.0)
    # composition: u_k = a_k (I - pinv(J_A) J_A) pinv(J_k) v_k
    contributions = []
    stacked = np.zeros((0, 4))
    for jac, rate, a in zip(jacobians, rates, activations, strict=True):
        x = np.linalg.pinv(jac) @ rate
        if stacked.shape[0]:
            x = (np.eye(4) - np.linalg.pinv(stacked) @ stacked) @ x
        contributions.append(a * x)
        stacked = np.vstack([stacked, jac])
    # priority-keeping saturation
    lim = snap.envelope
    u = np.zeros(4)
    for d in contributions:
        alpha = 1.0
        a2 = d[0] ** 2 + d[1] ** 2
        if a2 > 0:
            b = u[0] * d[0] + u[1] * d[1]
            c = min(u[0] ** 2 + u[1] ** 2 - lim.max_horizontal_m_s**2, 0.0)
            alpha = min(alpha, (-b + math.sqrt(b * b - a2 * c)) / a2)
        if d[2] > 0:
            alpha = min(alpha, (lim.max_up_m_s - u[2]) / d[2])
        elif d[2] < 0:
            alpha = min(alpha, (-lim.max_down_m_s - u[2]) / d[2])
        if d[3] > 0:
            alpha = min(alpha, (lim.max_yaw_rate_rad_s - u[3]) / d[3])
        elif d[3] < 0:
            alpha = min(alpha, (-lim.max_yaw_rate_rad_s - u[3]) / d[3])
        u = u + max(alpha, 0.0) * d
    return u


def time_us(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    for _ in range(min(200, repeat)):
        fn()
    samples = []
    gc.disable()
    try:
        for _ in range(repeat):
            t0 = time.perf_counter_ns()
            fn()
            samples.append(time.perf_counter_ns() - t0)
    finally:
        gc.enable()
    samples.sort()
    return statistics.median(samples) / 1e3, samples[int(0.9 * len(samples))] / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3000)
    parser.add_argument("--markdown", action="store_true", help="print a markdown table")
    args = parser.parse_args()
    params = ControllerParams()
    rows = []
    for n in (0, 2, 3, 10, 100, 1000):
        snap = snapshot(n)
        ctl = Controller(params)
        ours = np.array(ctl.step(snap).command.as_tuple())
        plain = plain_step(snap, params)
        diff = float(np.abs(ours - plain).max())
        if diff > 1e-6:  # a damped pivot (rows within damping_threshold of dependent) would differ
            raise SystemExit(f"builds disagree at {n} neighbours: {ours} vs {plain}")
        repeat = args.repeat if n < 100 else max(200, args.repeat // (10 if n < 1000 else 30))
        fast_med, fast_p90 = time_us(lambda s=snap, c=ctl: c.step(s), repeat)
        plain_med, plain_p90 = time_us(lambda s=snap: plain_step(s, params), repeat)
        close = len(ctl.step(snap).diagnostics.collision_ids)
        rows.append(
            (n, close, fast_med, fast_p90, plain_med, plain_p90, plain_med / fast_med, diff)
        )
    header = (
        "neighbours",
        "inside sigma_CA",
        "ours median us",
        "ours p90 us",
        "pinv median us",
        "pinv p90 us",
        "ratio",
        "max command diff",
    )
    if args.markdown:
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
        for r in rows:
            label = f"{r[0]} (paper case)" if r[0] == 2 else str(r[0])
            cells = (label, str(r[1]), *(f"{v:.1f}" for v in r[2:6]), f"{r[6]:.1f}x", f"{r[7]:.0e}")
            print("| " + " | ".join(cells) + " |")
    else:
        print(
            f"{'neighbours':>16} {'in sigma_CA':>11} {'ours med':>9} {'p90':>7} "
            f"{'pinv med':>9} {'p90':>7} {'ratio':>6} {'max diff':>9}  (us per step)"
        )
        for r in rows:
            label = f"{r[0]} (paper)" if r[0] == 2 else str(r[0])
            print(
                f"{label:>16} {r[1]:>11} {r[2]:>9.1f} {r[3]:>7.1f} {r[4]:>9.1f} {r[5]:>7.1f}"
                f" {r[6]:>5.1f}x {r[7]:>9.0e}"
            )


if __name__ == "__main__":
    main()
