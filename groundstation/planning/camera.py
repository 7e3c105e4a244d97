"""The camera footprint on flat ground: what a lane of the coverage path sees.

The camera has a square sensor with field of view `fov_deg` on both axes, is mounted facing the
direction of travel and pitched `gimbal_pitch_deg` below the horizon (-90 = nadir). Its footprint
on the ground is a trapezoid (a square for nadir). The planner uses a conservative rectangle
inside it: `swath_m` wide across track (the trapezoid's near, narrower edge) and reaching from
`back_m` behind to `front_m` ahead of the drone along track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmcore.errors import PlanError


@dataclass(frozen=True, slots=True)
class Footprint:
    """The conservative footprint rectangle (metres, along/across the direction of travel)."""

    swath_m: float
    back_m: float
    """Along-track reach behind the drone (negative: the footprint starts ahead of it)."""
    front_m: float
    """Along-track reach ahead of the drone."""

    @property
    def end_reach_m(self) -> float:
        """How far past a lane's end the footprint is sure to reach, whichever way it is flown."""
        return max(0.0, min(self.back_m, self.front_m))


def footprint(altitude_m: float, fov_deg: float, gimbal_pitch_deg: float) -> Footprint:
    """The footprint of the camera at `altitude_m` above flat ground."""
    if altitude_m <= 0.0:
        raise PlanError(f"altitude {altitude_m} m must be above the ground")
    if not 0.0 < fov_deg < 180.0:
        raise PlanError(f"camera field of view {fov_deg} deg must be in (0, 180)")
    if not -90.0 <= gimbal_pitch_deg <= 0.0:
        raise PlanError(f"gimbal pitch {gimbal_pitch_deg} deg must be in [-90, 0]")
    tilt_rad = math.radians(90.0 + gimbal_pitch_deg)  # from nadir, forward
    half_rad = math.radians(fov_deg) / 2.0
    if tilt_rad + half_rad >= math.radians(89.0):
        raise PlanError(
            f"camera pitched {gimbal_pitch_deg} deg with a {fov_deg} deg field of view sees the "
            "horizon: no bounded footprint"
        )
    tan_half = math.tan(half_rad)

    # A ray at image row v (in [-tan_half, tan_half], + = forward) meets the ground where its
    # downward component has descended altitude_m; along-track distance and the cross-track
    # half-width of that row (column at tan_half) scale with the same factor.
    def row(v: float) -> tuple[float, float]:
        down = math.cos(tilt_rad) - v * math.sin(tilt_rad)
        forward = math.sin(tilt_rad) + v * math.cos(tilt_rad)
        scale = altitude_m / down
        return forward * scale, tan_half * scale

    near_along_m, near_half_m = row(-tan_half)
    far_along_m, _ = row(tan_half)
    return Footprint(swath_m=2.0 * near_half_m, back_m=-near_along_m, front_m=far_along_m)
