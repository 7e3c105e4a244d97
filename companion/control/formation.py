"""The ring's geometry: a default radius, and what "non-overlapping fields of view" means.

The paper asks the drones on the ring to avoid overlapping fields of view but leaves the meaning
open; disjoint nadir footprints cannot be it (three drones at 20 m with a 90 deg camera would need
a ring wider than 23 m, where the target leaves every nadir view). Here it means, for n drones on
a ring around the target, all three of:
1. equal angular spacing: the bearings seen from the target are 2 pi / n apart (within a
   tolerance), so the views of the target come from n evenly spread directions;
2. each camera aimed at the target: the boresight (yaw, gimbal pitch) is within a tolerance of
   the direction to the target, so the target is at the centre of every view;
3. no teammate inside another's view frustum (a cone of half-angle fov / 2 around the boresight):
   no drone sees a teammate in front of the target, so the views are not of each other.
`ring_views_clear` checks the three from positions and camera attitudes.

For a ring of radius R at height h above the target, drone j seen from drone i (bearings Delta
apart) is at an angle off i's boresight with cos = R sin(Delta / 2) / sqrt(R^2 + h^2); so 3. holds
for every n as long as R < h cot(fov / 2) (R < h for a 90 deg camera).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.control.errors import ControlConfigError
from companion.control.types import Target

RING_CHORD_MARGIN = 1.5
"""The chord between ring neighbours is at least this many sigma_CA with the default radius."""
RING_MIN_RADIUS_M = 10.0
"""The default radius is never below this (a single drone or two still see the target obliquely)."""


def default_ring_radius_m(
    n_drones: int,
    sigma_ca_m: float = 10.0,
    chord_margin: float = RING_CHORD_MARGIN,
    min_radius_m: float = RING_MIN_RADIUS_M,
) -> float:
    """The smallest radius whose neighbour chord 2 R sin(pi / n) is chord_margin x sigma_CA.

    With the margin, drones settled on the ring are at least 1.5 sigma_CA apart: collision
    avoidance (active below sigma_CA) stays off on the ring and the two tasks never fight.
    n = 3, sigma_CA = 10 m: 8.66 m, raised to the 10 m minimum (chord 17.3 m).
    """
    if n_drones < 1:
        raise ControlConfigError("default_ring_radius_m", f"need >= 1 drone, got {n_drones}")
    if n_drones == 1:
        return min_radius_m
    chord_radius_m = chord_margin * sigma_ca_m / (2.0 * math.sin(math.pi / n_drones))
    return max(min_radius_m, chord_radius_m)


@dataclass(frozen=True, slots=True)
class CameraView:
    """One drone on the ring: position (mission ENU) and camera boresight (yaw, pitch)."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    pitch_rad: float


@dataclass(frozen=True, slots=True)
class RingViewReport:
    spacing_error_rad: float
    """Largest |gap - 2 pi / n| between bearing-adjacent drones."""
    aim_error_rad: float
    """Largest angle between a boresight and the direction to the target."""
    intrusions: tuple[tuple[int, int], ...]
    """(i, j): drone j is inside drone i's view frustum."""
    ok: bool


def _unit(x: float, y: float, z: float) -> tuple[float, float, float]:
    n = math.sqrt(x * x + y * y + z * z)
    return (x / n, y / n, z / n) if n > 0.0 else (0.0, 0.0, 0.0)


def _angle(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), c)  # accurate near 0 and pi


def ring_views_clear(
    views: Sequence[CameraView],
    target: Target,
    fov_rad: float = math.radians(90.0),
    spacing_tol_rad: float = math.radians(5.0),
    aim_tol_rad: float = math.radians(5.0),
) -> RingViewReport:
    """Check the three conditions of "non-overlapping fields of view" (module docstring)."""
    n = len(views)
    bearings = sorted(math.atan2(v.y_m - target.y_m, v.x_m - target.x_m) for v in views)
    spacing_error = 0.0
    if n >= 2:
        gaps = [bearings[i + 1] - bearings[i] for i in range(n - 1)]
        gaps.append(2.0 * math.pi - (bearings[-1] - bearings[0]))
        spacing_error = max(abs(g - 2.0 * math.pi / n) for g in gaps)
    aim_error = 0.0
    intrusions: list[tuple[int, int]] = []
    for i, v in enumerate(views):
        cp = math.cos(v.pitch_rad)
        bore = (cp * math.cos(v.yaw_rad), cp * math.sin(v.yaw_rad), math.sin(v.pitch_rad))
        to_target = _unit(target.x_m - v.x_m, target.y_m - v.y_m, target.z_m - v.z_m)
        aim_error = max(aim_error, _angle(bore, to_target))
        for j, w in enumerate(views):
            if i == j:
                continue
            to_mate = _unit(w.x_m - v.x_m, w.y_m - v.y_m, w.z_m - v.z_m)
            if _angle(bore, to_mate) < 0.5 * fov_rad:
                intrusions.append((i, j))
    ok = spacing_error <= spacing_tol_rad and aim_error <= aim_tol_rad and not intrusions
    return RingViewReport(spacing_error, aim_error, tuple(intrusions), ok)
