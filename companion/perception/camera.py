"""The camera model: a pinhole frustum with a square field of view, a gimbal pitch and a range.

Frames: mission ENU (x east, y north, z up, metres). A camera pointing is a yaw (radians, CCW
from east, like the drone's yaw) and a pitch (radians, negative below the horizon; -pi/2 looks
straight down). The image axes: `right` = the pointing yaw's right-hand side on the ground
plane, `up` = right x forward (for a nadir camera, image up is the pointing yaw's direction).

A point P is in view from camera position C with pointing (yaw, pitch) when, with d = P - C,
depth = d . forward > 0, |d . right| <= depth tan(fov_h / 2), |d . up| <= depth tan(fov_v / 2)
and |d| <= range_m. `footprint` is exactly the set of ground points for which that holds (the
range disc approximated by a 64-gon, inscribed, so the polygon never claims more than is seen).

Aiming, as in the paper: along the direction of travel in patrol (`pointing_along_travel`,
pitch = the gimbal's set pitch), at the target in Phases 2 and 3 (`pointing_at`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from shapely.geometry import Point, Polygon

Vec3 = tuple[float, float, float]
Point2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Field of view (full angles, radians), the patrol gimbal pitch (radians) and range (m)."""

    fov_h_rad: float = math.pi / 2.0
    fov_v_rad: float = math.pi / 2.0
    gimbal_pitch_rad: float = -math.pi / 2.0
    range_m: float = 80.0

    def __post_init__(self) -> None:
        for name, fov in (("fov_h_rad", self.fov_h_rad), ("fov_v_rad", self.fov_v_rad)):
            if not 0.0 < fov < math.pi:
                raise ValueError(f"{name} must be in (0, pi), got {fov}")
        if not -math.pi / 2.0 <= self.gimbal_pitch_rad <= 0.0:
            raise ValueError(f"gimbal_pitch_rad must be in [-pi/2, 0], got {self.gimbal_pitch_rad}")
        if not self.range_m > 0.0:
            raise ValueError(f"range_m must be > 0, got {self.range_m}")

    @classmethod
    def from_degrees(
        cls, fov_deg: float = 90.0, gimbal_pitch_deg: float = -90.0, range_m: float = 80.0
    ) -> CameraModel:
        """A square field of view `fov_deg` wide, as the plan's `camera_fov_deg` describes."""
        fov_rad = math.radians(fov_deg)
        return cls(fov_rad, fov_rad, math.radians(gimbal_pitch_deg), range_m)


@dataclass(frozen=True, slots=True)
class CameraPointing:
    yaw_rad: float
    pitch_rad: float


def _axes(pointing: CameraPointing) -> tuple[Vec3, Vec3, Vec3]:
    """(forward, right, up) unit vectors of the camera in the ENU frame."""
    cy, sy = math.cos(pointing.yaw_rad), math.sin(pointing.yaw_rad)
    cp, sp = math.cos(pointing.pitch_rad), math.sin(pointing.pitch_rad)
    forward = (cp * cy, cp * sy, sp)
    right = (sy, -cy, 0.0)
    up = (-sp * cy, -sp * sy, cp)  # right x forward
    return forward, right, up


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def pointing_along_travel(
    camera: CameraModel,
    yaw_rad: float,
    vx_m_s: float,
    vy_m_s: float,
    min_speed_m_s: float = 0.5,
) -> CameraPointing:
    """Patrol: the camera faces the horizontal velocity (the drone's yaw when nearly still)."""
    if math.hypot(vx_m_s, vy_m_s) >= min_speed_m_s:
        yaw_rad = math.atan2(vy_m_s, vx_m_s)
    return CameraPointing(yaw_rad, camera.gimbal_pitch_rad)


def pointing_at(position: Vec3, target: Vec3) -> CameraPointing:
    """Phases 2 and 3: the camera axis passes through `target`."""
    dx, dy, dz = (target[i] - position[i] for i in range(3))
    horizontal_m = math.hypot(dx, dy)
    yaw_rad = math.atan2(dy, dx) if horizontal_m > 1e-9 else 0.0
    return CameraPointing(yaw_rad, math.atan2(dz, horizontal_m))


def in_view(camera: CameraModel, position: Vec3, pointing: CameraPointing, point: Vec3) -> bool:
    """Is `point` inside the view frustum (and range) of the camera at `position`?"""
    d = (point[0] - position[0], point[1] - position[1], point[2] - position[2])
    if _dot(d, d) > camera.range_m**2:
        return False
    forward, right, up = _axes(pointing)
    depth = _dot(d, forward)
    if depth <= 0.0:
        return False
    return abs(_dot(d, right)) <= depth * math.tan(camera.fov_h_rad / 2.0) and abs(
        _dot(d, up)
    ) <= depth * math.tan(camera.fov_v_rad / 2.0)


def _clip(polygon: list[Point2], a: float, b: float, c: float) -> list[Point2]:
    """Sutherland-Hodgman: the part of a convex polygon where a x + b y <= c."""
    out: list[Point2] = []
    for i, p in enumerate(polygon):
        q = polygon[(i + 1) % len(polygon)]
        fp, fq = a * p[0] + b * p[1] - c, a * q[0] + b * q[1] - c
        if fp <= 0.0:
            out.append(p)
        if (fp < 0.0) != (fq < 0.0) and fp != fq:
            s = fp / (fp - fq)
            out.append((p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])))
    return out


def footprint(
    camera: CameraModel, position: Vec3, pointing: CameraPointing, ground_z_m: float = 0.0
) -> Polygon:
    """The ground area in view (a convex polygon; empty when the camera sees no ground)."""
    height_m = position[2] - ground_z_m
    if height_m <= 0.0 or height_m >= camera.range_m:
        return Polygon()
    reach_m = math.sqrt(camera.range_m**2 - height_m**2)
    cx, cy = position[0], position[1]
    square: list[Point2] = [
        (cx - reach_m, cy - reach_m),
        (cx + reach_m, cy - reach_m),
        (cx + reach_m, cy + reach_m),
        (cx - reach_m, cy + reach_m),
    ]
    forward, right, up = _axes(pointing)
    th, tv = math.tan(camera.fov_h_rad / 2.0), math.tan(camera.fov_v_rad / 2.0)
    negf = (-forward[0], -forward[1], -forward[2])
    normals: list[Vec3] = [negf]  # n . d <= 0 for each face of the frustum
    for axis, t in ((right, th), (up, tv)):
        for sign in (1.0, -1.0):
            normals.append(
                (
                    sign * axis[0] - t * forward[0],
                    sign * axis[1] - t * forward[1],
                    sign * axis[2] - t * forward[2],
                )
            )
    polygon = square
    for n in normals:
        # n . (P - C) <= 0 with P = (x, y, ground_z):  n_x x + n_y y <= n . C - n_z ground_z
        c = _dot(n, position) - n[2] * ground_z_m
        polygon = _clip(polygon, n[0], n[1], c)
        if len(polygon) < 3:
            return Polygon()
    disc = Point(cx, cy).buffer(reach_m, quad_segs=16)
    return Polygon(polygon).intersection(disc)


def footprint_length_m(area: Polygon, yaw_rad: float) -> float:
    """The footprint's extent along the direction `yaw_rad` (the direction of travel)."""
    if area.is_empty:
        return 0.0
    ux, uy = math.cos(yaw_rad), math.sin(yaw_rad)
    along = [x * ux + y * uy for x, y in area.exterior.coords]
    return max(along) - min(along)


def max_confirmation_speed_m_s(
    footprint_length_m: float, frame_rate_hz: float, frames: int
) -> float:
    """The fastest ground speed at which a point stays in view for `frames` successive frames.

    PAPER-NOTES: speed <= footprint length x frame rate / m. (Strictly, m frames span m - 1
    intervals; the paper's bound is the conservative one and is the one used here.)
    """
    if frames < 1 or not frame_rate_hz > 0.0:
        raise ValueError("frames must be >= 1 and frame_rate_hz > 0")
    return footprint_length_m * frame_rate_hz / frames


def ground_point_of_ray(
    position: Vec3,
    pointing: CameraPointing,
    camera: CameraModel,
    u_norm: float,
    v_norm: float,
    ground_z_m: float = 0.0,
) -> Vec3 | None:
    """Where the ray through image point (u, v) meets the ground, or None if it does not.

    (u, v) in [-1, 1]: u to the right, v up, (0, 0) the image centre. For real detectors that
    report boxes in the image.
    """
    forward, right, up = _axes(pointing)
    th, tv = math.tan(camera.fov_h_rad / 2.0), math.tan(camera.fov_v_rad / 2.0)
    ray = [forward[i] + u_norm * th * right[i] + v_norm * tv * up[i] for i in range(3)]
    if ray[2] >= -1e-12:
        return None
    s = (ground_z_m - position[2]) / ray[2]
    return (position[0] + s * ray[0], position[1] + s * ray[1], ground_z_m)


def teammates_in_view(
    camera: CameraModel,
    positions: Sequence[tuple[int, Vec3]],
    target: Vec3,
) -> list[tuple[int, int]]:
    """Pairs (viewer, seen) of drones where `seen` is inside `viewer`'s frustum, every camera
    aimed at `target`. The ring's "non-overlapping fields of view" means this list is empty."""
    pairs: list[tuple[int, int]] = []
    for viewer, p_viewer in positions:
        aim = pointing_at(p_viewer, target)
        pairs.extend(
            (viewer, seen)
            for seen, p_seen in positions
            if seen != viewer and in_view(camera, p_viewer, aim, p_seen)
        )
    return pairs


def points_in_view(
    camera: CameraModel, position: Vec3, pointing: CameraPointing, points: Iterable[Vec3]
) -> list[Vec3]:
    return [p for p in points if in_view(camera, position, pointing, p)]
