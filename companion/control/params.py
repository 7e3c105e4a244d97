"""Controller gains and thresholds, each with its unit. Built once; validated when built."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields

from companion.control.errors import ControlConfigError


class Composition(enum.Enum):
    """How lower tasks are projected out of the way of higher ones."""

    STRICT = "strict"
    """Null space of the stacked Jacobians of all higher tasks (Antonelli 2008): strict priority."""
    PAPER_EQ7 = "paper_eq7"
    """The paper's eq. (7): product of each higher task's own projector. Strict only for 2 tasks."""


NON_NEGATIVE = frozenset({"track_lead_s", "track_gain_rate_1_m_s"})


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Gains (1/s: a task error decays as exp(-gain t) when the task acts alone), distances (m)."""

    # guided navigation
    k_position_1_s: float = 1.0
    """Position feedback gain: v = w_dot + k (w - p)."""
    k_yaw_1_s: float = 1.5
    """Yaw feedback gain (yaw and camera-pointing tasks)."""
    heading_min_speed_m_s: float = 0.5
    """TRACK without a yaw reference faces along w_dot only above this speed."""
    goto_cruise_speed_m_s: float = 5.0
    """GOTO speed when the objective gives none."""
    track_lead_s: float = 1.0
    """Corner anticipation (TRACK): the feed-forward is w_dot + lead x w_ddot, w_ddot the change
    of the reference's velocity since the last tick; about the vehicle's velocity lag."""
    track_lead_max_accel_m_s2: float = 2.5
    """Cap on the reference acceleration the lead uses (a reference whose velocity jumps)."""
    track_gain_rate_1_m_s: float = 0.05
    """TRACK: adaptation rate of the extra feed-forward gain c ((1 + c) w_dot): dc/dt = rate x
    the along-track error (m) while the reference moves; 0 = off (see docs/controller.md)."""
    track_gain_max: float = 0.6
    """Upper bound of c (the vehicle reaching at most 1/(1 + c) of the commanded speed)."""

    # collision avoidance
    sigma_ca_m: float = 10.0
    """Activation distance sigma_CA; also the desired separation d_s the push restores."""
    k_ca_1_s: float = 2.0
    """Push gain lambda: desired separation rate lambda (sigma_CA - sigma) when fully active."""
    ca_ramp_m: float = 1.5
    """Smooth activation: 0 at sigma_CA, 1 at sigma_CA - ca_ramp_m (smoothstep in between)."""
    ca_release_m: float = 1.0
    """Hysteresis: a neighbour leaves the stack only beyond sigma_CA + ca_release_m."""
    yield_speed_m_s: float = 1.5
    """Sideways speed of the yield task while collision avoidance is active (0 < ...)."""
    neighbour_radius_m: float = 30.0
    """Neighbours farther than this are not looked at beyond one distance test (bounded cost)."""

    # camera and ring
    k_ring_radius_1_s: float = 0.8
    k_ring_altitude_1_s: float = 1.0
    k_ring_spacing_1_s: float = 0.4
    """Cyclic pursuit gain on the bearing gaps: theta_dot = omega + k (gap_ahead - gap_behind)/2."""
    ring_speed_m_s: float = 5.0
    """Cap on the ring's radial approach speed and on its tangential (spacing) speed."""
    ring_approach_near_m: float = 3.0
    ring_approach_far_m: float = 15.0
    """RING: farther than radius + far from the target the drone flies straight at its slot (its
    bearing plus the half gap imbalance, on the ring); within radius + near the ring tasks alone
    act; smoothstep blend in between."""
    ring_capture_radius_factor: float = 4.0
    """RingSpec.member_ids None: neighbours within this many ring radii of the target are in."""

    # keep-in / keep-out
    fence_margin_m: float = 5.0
    """The fence's barrier brings an approach to rest at half this distance from a boundary."""
    fence_margin_z_m: float = 2.0
    """The same for the altitude band."""
    fence_band_m_s: float = 0.5
    """A fence task blends in over this much violation of its barrier (smoothstep, m/s)."""
    fence_above_collision: bool = True
    """Stack order: the fence above collision avoidance (default), or below it (the paper's
    literal "collision avoidance at the top"); see docs/controller.md."""
    k_fence_1_s: float = 1.0
    """Barrier gain: the distance rate d_dot >= -k (d - margin / 2)."""

    # composition
    composition: Composition = Composition.STRICT
    damping_threshold: float = 0.1
    """Variable damping (Chiaverini 1997): a normalized pivot s below this is damped, the damping
    lambda^2 = threshold^2 (1 - (s/threshold)^2), so the projector fades as (s/threshold)^2."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in NON_NEGATIVE:
                if not (math.isfinite(value) and value >= 0.0):
                    raise ControlConfigError(
                        "ControllerParams", f"{f.name} must be >= 0, got {value}"
                    )
            elif isinstance(value, float) and not (math.isfinite(value) and value > 0.0):
                raise ControlConfigError("ControllerParams", f"{f.name} must be > 0, got {value}")
        if self.damping_threshold >= 1.0:
            raise ControlConfigError("ControllerParams", "damping_threshold must be < 1")
        if self.neighbour_radius_m < self.sigma_ca_m + self.ca_release_m:
            raise ControlConfigError(
                "ControllerParams", "neighbour_radius_m must cover sigma_ca_m + ca_release_m"
            )
        if self.ring_approach_near_m >= self.ring_approach_far_m:
            raise ControlConfigError(
                "ControllerParams", "ring_approach_near_m must be < ring_approach_far_m"
            )
        if self.ca_ramp_m >= self.sigma_ca_m:
            raise ControlConfigError("ControllerParams", "ca_ramp_m must be < sigma_ca_m")
