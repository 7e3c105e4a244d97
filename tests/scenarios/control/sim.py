"""A small in-process kinematic swarm for closed-loop controller tests (simulated time, no I/O).

Each drone integrates p_dot = v, psi_dot = omega, where v follows the command through a
first-order lag of time constant `tau_s` (0 = the paper's p_dot = u exactly). The command is the
controller's output, which is already within the vehicle limits; the model clips it again so that
a test can never pass on a command the vehicle would not fly. Neighbours see each other's state at
the start of the tick, optionally `delay_ticks` old (a stale pose stream).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from companion.control import (
    Controller,
    ControlOutput,
    Geofence,
    Neighbour,
    Objective,
    OwnState,
    Snapshot,
)
from companion.motion import VelocityEnvelope


@dataclass
class Body:
    drone_id: int
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0

    def own(self) -> OwnState:
        return OwnState(
            self.x_m, self.y_m, self.z_m, self.yaw_rad, self.vx_m_s, self.vy_m_s, self.vz_m_s
        )

    def as_neighbour(self) -> Neighbour:
        return Neighbour(
            self.drone_id, self.x_m, self.y_m, self.z_m, self.vx_m_s, self.vy_m_s, self.vz_m_s
        )


@dataclass
class History:
    t_s: list[float] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)  # per tick: (n, 4) x, y, z, yaw
    commands: list[np.ndarray] = field(default_factory=list)  # per tick: (n, 4)
    outputs: list[list[ControlOutput]] = field(default_factory=list)

    def pose_array(self) -> np.ndarray:
        """(ticks, n, 4)"""
        return np.array(self.poses)

    def min_pairwise_distance_m(self) -> float:
        p = self.pose_array()[:, :, :3]
        n = p.shape[1]
        best = math.inf
        for i in range(n):
            for j in range(i + 1, n):
                best = min(best, float(np.min(np.linalg.norm(p[:, i] - p[:, j], axis=1))))
        return best


ObjectiveFn = Callable[[float, Body], Objective]


def simulate(
    bodies: list[Body],
    objective: ObjectiveFn,
    duration_s: float,
    dt_s: float = 0.05,
    tau_s: float = 0.0,
    delay_ticks: int = 0,
    limits: VelocityEnvelope | None = None,
    fence: Geofence | None = None,
    controllers: list[Controller] | None = None,
) -> History:
    limits = limits or VelocityEnvelope()
    controllers = controllers or [Controller() for _ in bodies]
    history = History()
    past: list[list[Neighbour]] = []
    steps = round(duration_s / dt_s)
    for k in range(steps + 1):
        t = k * dt_s
        now = [b.as_neighbour() for b in bodies]
        past.append(now)
        seen = past[max(0, len(past) - 1 - delay_ticks)]
        outputs = []
        for i, (body, ctl) in enumerate(zip(bodies, controllers, strict=True)):
            neighbours = tuple(n for j, n in enumerate(seen) if j != i)
            snap = Snapshot(
                t, body.drone_id, body.own(), objective(t, body), neighbours, fence, limits
            )
            outputs.append(ctl.step(snap))
        history.t_s.append(t)
        history.poses.append(np.array([[b.x_m, b.y_m, b.z_m, b.yaw_rad] for b in bodies]))
        history.commands.append(np.array([o.command.as_tuple() for o in outputs]))
        history.outputs.append(outputs)
        if k == steps:
            break
        for body, out in zip(bodies, outputs, strict=True):
            _advance(body, out, dt_s, tau_s, limits)
    return history


def _advance(
    body: Body, out: ControlOutput, dt_s: float, tau_s: float, limits: VelocityEnvelope
) -> None:
    vx, vy, vz, omega = out.command.as_tuple()
    speed = math.hypot(vx, vy)
    if speed > limits.max_horizontal_m_s:
        vx, vy = vx * limits.max_horizontal_m_s / speed, vy * limits.max_horizontal_m_s / speed
    vz = min(limits.max_up_m_s, max(-limits.max_down_m_s, vz))
    omega = min(limits.max_yaw_rate_rad_s, max(-limits.max_yaw_rate_rad_s, omega))
    if tau_s > 0.0:
        g = min(1.0, dt_s / tau_s)
        body.vx_m_s += g * (vx - body.vx_m_s)
        body.vy_m_s += g * (vy - body.vy_m_s)
        body.vz_m_s += g * (vz - body.vz_m_s)
    else:
        body.vx_m_s, body.vy_m_s, body.vz_m_s = vx, vy, vz
    body.x_m += body.vx_m_s * dt_s
    body.y_m += body.vy_m_s * dt_s
    body.z_m += body.vz_m_s * dt_s
    body.yaw_rad = math.remainder(body.yaw_rad + omega * dt_s, 2.0 * math.pi)
