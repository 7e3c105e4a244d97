"""The supervisor: the task stack of each mode, and collision avoidance raised to the top.

Stack, highest priority first:
1. fence constraints (velocity barriers) a command could break (keep-in polygon edges,
   altitude band, no-fly edges);
2. one collision task per engaged neighbour, closest first, then the sideways "yield" task that
   breaks head-on deadlocks (see `YieldTask`);
3. the mode's own tasks:
   HOLD   position (hold point, w_dot = 0), yaw (reference yaw, else hold the current yaw)
   TRACK  position (w, w_dot), yaw (reference yaw, else along w_dot, else hold)
   ORBIT  position (w, w_dot on the circle), camera yaw on the target
   RING   ring shape (radius, altitude), ring spacing (cyclic pursuit), camera yaw on the target
   GOTO   position (goal, speed capped at the cruise speed), yaw (reference, else face the goal)

The fence sits above collision avoidance (`ControllerParams.fence_above_collision`, default True;
False puts it just below, the paper's literal "collision avoidance at the top"): it is a hard
airspace limit, it leaves a null space
of at least two dimensions in which collision avoidance still acts, and a push out of the
keep-in polygon or into a no-fly zone (a building) is not an acceptable way to avoid a teammate.

Hysteresis: a neighbour enters the stack when it comes closer than sigma_CA and leaves it only
beyond sigma_CA + ca_release_m. (The command is continuous regardless, since the task's smooth
activation is zero at and beyond sigma_CA; the hysteresis keeps the stack and the logs from
flickering when a neighbour hovers at the threshold.)
Cost: neighbours are scanned once (one squared distance each); only those within
neighbour_radius_m are considered further, so the composer's cost is bounded by the number of
close neighbours, at most a handful in practice, never the swarm size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.control.params import ControllerParams
from companion.control.tasks.base import Task, smoothstep
from companion.control.tasks.camera import CameraYawTask, gimbal_pitch_rad
from companion.control.tasks.collision import CollisionTask, YieldTask
from companion.control.tasks.geofence import active_boundary_tasks
from companion.control.tasks.navigation import PositionTask, YawTask
from companion.control.tasks.ring import RingShapeTask, RingSpacingTask, ring_slot_xy
from companion.control.types import ControlMode, Snapshot, Vec4

GOTO_FACE_GOAL_FULL_M = 5.0
"""GOTO without a yaw reference faces the goal; the yaw gain fades to 0 within this range."""


class NonFiniteInput(ValueError):
    """A NaN or infinity in the snapshot (the controller answers with a zero command)."""


@dataclass(frozen=True, slots=True)
class Stack:
    """The tick's tasks in priority order and what the supervisor decided on the way."""

    tasks: list[Task]
    fence_indices: tuple[int, ...]
    """Where the fence's barrier tasks are in `tasks` (their activation is the controller's)."""
    engaged_ids: frozenset[int]
    collision_ids: tuple[int, ...]
    gimbal_pitch_rad: float | None


def _ring_approach(
    snap: Snapshot, params: ControllerParams, members: list[tuple[int, float]]
) -> tuple[float, float, float]:
    """(b, vx, vy): the straight flight to the ring slot, at most the ring speed, relative to
    the target's motion, and its weight b (1 beyond radius + far, 0 within radius + near)."""
    objective = snap.objective
    ring, target = objective.ring, objective.target
    assert ring is not None and target is not None
    own = snap.own
    rho = math.hypot(own.x_m - target.x_m, own.y_m - target.y_m)
    near, far = params.ring_approach_near_m, params.ring_approach_far_m
    b = smoothstep((rho - ring.radius_m - near) / (far - near))
    if b <= 0.0:
        return (0.0, 0.0, 0.0)
    sx, sy = ring_slot_xy(target, ring.radius_m, snap.drone_id, own.x_m, own.y_m, members)
    k = params.k_ring_radius_1_s
    vx, vy = k * (sx - own.x_m), k * (sy - own.y_m)
    speed = math.hypot(vx, vy)
    if speed > params.ring_speed_m_s:
        vx, vy = vx * params.ring_speed_m_s / speed, vy * params.ring_speed_m_s / speed
    return (b, vx + target.vx_m_s, vy + target.vy_m_s)


def build_stack(
    snap: Snapshot,
    params: ControllerParams,
    engaged: frozenset[int],
    track_feedforward: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Stack:
    """The task stack for this snapshot; `engaged` = neighbours in the stack at the last tick,
    `track_feedforward` what TRACK adds to w_dot (the controller's corner lead and integral).

    Raises NonFiniteInput if any number it reads is NaN or infinite.
    """
    own = snap.own
    p: Vec4 = (own.x_m, own.y_m, own.z_m, own.yaw_rad)
    objective = snap.objective
    ring = objective.ring if objective.mode is ControlMode.RING else None
    target = objective.target

    # one pass over the neighbours: collision candidates and, for RING, the members' bearings
    radius2 = params.neighbour_radius_m**2
    engage_m = params.sigma_ca_m
    release_m = params.sigma_ca_m + params.ca_release_m
    close: list[tuple[float, CollisionTask]] = []
    members: list[tuple[int, float]] = []
    capture2 = 0.0
    if ring is not None and target is not None and ring.member_ids is None:
        capture2 = (params.ring_capture_radius_factor * ring.radius_m) ** 2
    x, y, z = own.x_m, own.y_m, own.z_m
    own_id = snap.drone_id
    for n in snap.neighbours:
        if n.drone_id == own_id:  # our own pose echoed back by the bus: not a neighbour
            continue
        dx, dy, dz = x - n.x_m, y - n.y_m, z - n.z_m
        d2 = dx * dx + dy * dy + dz * dz
        if not math.isfinite(d2 + n.vx_m_s + n.vy_m_s + n.vz_m_s):
            raise NonFiniteInput(f"neighbour {n.drone_id}")
        if d2 < radius2:
            d = math.sqrt(d2)
            if d < engage_m or (d <= release_m and n.drone_id in engaged):
                task = CollisionTask(
                    snap.drone_id,
                    n.drone_id,
                    (n.x_m, n.y_m, n.z_m),
                    (n.vx_m_s, n.vy_m_s, n.vz_m_s),
                    params.sigma_ca_m,
                    params.k_ca_1_s,
                    params.ca_ramp_m,
                )
                close.append((d, task))
        if ring is not None and target is not None:
            tx, ty = n.x_m - target.x_m, n.y_m - target.y_m
            if (ring.member_ids is None and tx * tx + ty * ty < capture2) or (
                ring.member_ids is not None and n.drone_id in ring.member_ids
            ):
                members.append((n.drone_id, math.atan2(ty, tx)))
    close.sort(key=lambda item: (item[0], item[1].neighbour_id))

    fence_tasks: list[Task] = []
    if snap.fence is not None:
        fence_tasks.extend(
            active_boundary_tasks(
                snap.fence,
                p,
                params.fence_margin_m,
                params.fence_margin_z_m,
                params.k_fence_1_s,
                snap.envelope.max_horizontal_m_s,
                max(snap.envelope.max_up_m_s, snap.envelope.max_down_m_s),
            )
        )
    tasks: list[Task] = list(fence_tasks) if params.fence_above_collision else []
    first_fence = 0
    tasks.extend(task for _, task in close)
    if close:
        sideways = YieldTask.from_collisions([t for _, t in close], p, params.yield_speed_m_s)
        if sideways is not None:
            tasks.append(sideways)
    if not params.fence_above_collision:
        first_fence = len(tasks)
        tasks.extend(fence_tasks)
    fence_indices = tuple(range(first_fence, first_fence + len(fence_tasks)))
    pitch: float | None = None
    mode = objective.mode
    ref = objective.reference
    if mode is ControlMode.RING:
        assert ring is not None and target is not None
        approach = _ring_approach(snap, params, members)
        tasks.append(
            RingShapeTask(
                target,
                ring.radius_m,
                ring.altitude_m,
                snap.drone_id,
                params.k_ring_radius_1_s,
                params.k_ring_altitude_1_s,
                params.ring_speed_m_s,
                approach=approach,
            )
        )
        tasks.append(
            RingSpacingTask(
                target,
                snap.drone_id,
                members,
                ring.omega_rad_s,
                params.k_ring_spacing_1_s,
                params.ring_speed_m_s,
                approach=approach,
            )
        )
        tasks.append(CameraYawTask(target, own.vx_m_s, own.vy_m_s, params.k_yaw_1_s))
        pitch = gimbal_pitch_rad(x, y, z, target)
    else:
        assert ref is not None
        w = (ref.x_m, ref.y_m, ref.z_m)
        if not math.isfinite(
            ref.x_m
            + ref.y_m
            + ref.z_m
            + ref.vx_m_s
            + ref.vy_m_s
            + ref.vz_m_s
            + ref.yaw_rate_rad_s
            + (ref.yaw_rad or 0.0)
        ):
            raise NonFiniteInput("reference")
        if mode is ControlMode.HOLD:
            tasks.append(PositionTask(w, (0.0, 0.0, 0.0), params.k_position_1_s))
            yaw_d = own.yaw_rad if ref.yaw_rad is None else ref.yaw_rad
            tasks.append(YawTask(yaw_d, 0.0, params.k_yaw_1_s))
        elif mode is ControlMode.GOTO:
            cruise = objective.cruise_speed_m_s or params.goto_cruise_speed_m_s
            tasks.append(PositionTask(w, (0.0, 0.0, 0.0), params.k_position_1_s, cruise))
            if ref.yaw_rad is not None:
                tasks.append(YawTask(ref.yaw_rad, 0.0, params.k_yaw_1_s))
            else:
                ex, ey = ref.x_m - x, ref.y_m - y
                fade = min(1.0, math.hypot(ex, ey) / GOTO_FACE_GOAL_FULL_M)
                tasks.append(YawTask(math.atan2(ey, ex), 0.0, params.k_yaw_1_s * fade))
        else:  # TRACK, ORBIT
            w_dot = (ref.vx_m_s, ref.vy_m_s, ref.vz_m_s)
            if mode is ControlMode.TRACK:
                w_dot = (
                    w_dot[0] + track_feedforward[0],
                    w_dot[1] + track_feedforward[1],
                    w_dot[2] + track_feedforward[2],
                )
            tasks.append(PositionTask(w, w_dot, params.k_position_1_s))
            if mode is ControlMode.ORBIT:
                assert target is not None
                tasks.append(CameraYawTask(target, own.vx_m_s, own.vy_m_s, params.k_yaw_1_s))
                pitch = gimbal_pitch_rad(x, y, z, target)
            elif ref.yaw_rad is not None:
                tasks.append(YawTask(ref.yaw_rad, ref.yaw_rate_rad_s, params.k_yaw_1_s))
            elif math.hypot(ref.vx_m_s, ref.vy_m_s) > params.heading_min_speed_m_s:
                tasks.append(YawTask(math.atan2(ref.vy_m_s, ref.vx_m_s), 0.0, params.k_yaw_1_s))
            else:
                tasks.append(YawTask(own.yaw_rad, 0.0, params.k_yaw_1_s))
    collision_ids = tuple(task.neighbour_id for _, task in close)
    return Stack(tasks, fence_indices, frozenset(collision_ids), collision_ids, pitch)
