"""What the controller reads and writes each tick: immutable, typed, in the mission ENU frame.

The mission layer builds one `Snapshot` per control tick (own state, fresh neighbours, mission
time, the `Objective` it has selected) and the controller answers with a `ControlOutput`: the
velocity command u = [vx, vy, vz, omega] (ENU, m/s and rad/s), the gimbal pitch the camera should
take, and a `Diagnostics` record. Frames: x east, y north, z up (metres, mission frame); yaw
counter-clockwise from +x (east), radians.

Per-tick records (`OwnState`, `Neighbour`, `Reference`, `Snapshot`) are not validated when built
(that would cost time every tick); the controller checks them for finiteness and answers a
non-finite input with a zero command and a counted fault. Configuration-like records
(`Target`, `RingSpec`, `Objective`) are validated when built and raise
`ControlConfigError`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from companion.control.errors import ControlConfigError
from companion.control.fence import Geofence
from companion.motion import DEFAULT_ENVELOPE, VelocityEnu, VelocityEnvelope


def _require_finite(what: str, values: tuple[float, ...]) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ControlConfigError(what, f"non-finite value in {values}")


Vec4 = tuple[float, float, float, float]
"""A pose [x_m, y_m, z_m, yaw_rad] or a command [vx_m_s, vy_m_s, vz_m_s, omega_rad_s]."""


class ControlMode(enum.Enum):
    """The control modes the mission layer selects; each has its own task stack."""

    HOLD = "hold"
    """Hold a point (reference position, its yaw or the current yaw); w_dot ignored."""
    TRACK = "track"
    """Follow a time-parameterized reference w(t), w_dot(t): patrol lanes or any trajectory."""
    ORBIT = "orbit"
    """Follow a circular reference around a target (see `orbit_reference`), camera on it."""
    RING = "ring"
    """Converge onto a ring around a target, equal spacing by bearing, camera on the target."""
    GOTO = "goto"
    """Fly straight to a goal point at no more than a cruise speed, then hold there."""


@dataclass(frozen=True, slots=True)
class OwnState:
    """This drone's measured pose and velocity (mission ENU frame)."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0

    def pose(self) -> Vec4:
        return (self.x_m, self.y_m, self.z_m, self.yaw_rad)


@dataclass(frozen=True, slots=True)
class Neighbour:
    """A teammate's last fresh position and velocity (ENU); the caller drops stale ones."""

    drone_id: int
    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class Reference:
    """The reference w(t) and its derivative w_dot(t) at the current mission time, as numbers.

    `yaw_rad` None means "no yaw reference": TRACK faces along w_dot when it is faster than
    `ControllerParams.heading_min_speed_m_s`, otherwise (and in HOLD / GOTO) holds the current yaw.
    """

    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0
    yaw_rad: float | None = None
    yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True, slots=True)
class Target:
    """A point on the ground (or anywhere) the camera aims at; the ring's centre."""

    x_m: float
    y_m: float
    z_m: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0

    def __post_init__(self) -> None:
        _require_finite("Target", (self.x_m, self.y_m, self.z_m, self.vx_m_s, self.vy_m_s))


@dataclass(frozen=True, slots=True)
class RingSpec:
    """A ring around the target: radius, altitude (absolute z, mission frame), rotation rate.

    `member_ids`: the teammates that share the ring (the mission layer knows who answered the
    alert); None means every neighbour within `ControllerParams.ring_capture_radius_factor`
    ring radii of the target. Use `default_ring_radius_m` for a radius that keeps the chord
    between ring neighbours above sigma_CA with margin.
    """

    radius_m: float
    altitude_m: float
    omega_rad_s: float = 0.0
    member_ids: frozenset[int] | None = None

    def __post_init__(self) -> None:
        _require_finite("RingSpec", (self.radius_m, self.altitude_m, self.omega_rad_s))
        if self.radius_m <= 0.0:
            raise ControlConfigError("RingSpec", f"radius_m must be > 0, got {self.radius_m}")


@dataclass(frozen=True, slots=True)
class Objective:
    """The selected mode and its parameters. Build with the class methods."""

    mode: ControlMode
    reference: Reference | None = None
    target: Target | None = None
    ring: RingSpec | None = None
    cruise_speed_m_s: float | None = None

    def __post_init__(self) -> None:
        needs_reference = self.mode in (
            ControlMode.HOLD,
            ControlMode.TRACK,
            ControlMode.ORBIT,
            ControlMode.GOTO,
        )
        if needs_reference and self.reference is None:
            raise ControlConfigError("Objective", f"{self.mode.name} needs a reference")
        if self.mode in (ControlMode.ORBIT, ControlMode.RING) and self.target is None:
            raise ControlConfigError("Objective", f"{self.mode.name} needs a target")
        if self.mode is ControlMode.RING and self.ring is None:
            raise ControlConfigError("Objective", "RING needs a RingSpec")
        if self.cruise_speed_m_s is not None and not self.cruise_speed_m_s > 0.0:
            raise ControlConfigError(
                "Objective", f"cruise_speed_m_s must be > 0, got {self.cruise_speed_m_s}"
            )

    @classmethod
    def hold(cls, x_m: float, y_m: float, z_m: float, yaw_rad: float | None = None) -> Objective:
        return cls(ControlMode.HOLD, reference=Reference(x_m, y_m, z_m, yaw_rad=yaw_rad))

    @classmethod
    def track(cls, reference: Reference) -> Objective:
        return cls(ControlMode.TRACK, reference=reference)

    @classmethod
    def orbit(cls, reference: Reference, target: Target) -> Objective:
        return cls(ControlMode.ORBIT, reference=reference, target=target)

    @classmethod
    def ring_around(cls, target: Target, ring: RingSpec) -> Objective:
        return cls(ControlMode.RING, target=target, ring=ring)

    @classmethod
    def goto(
        cls,
        x_m: float,
        y_m: float,
        z_m: float,
        cruise_speed_m_s: float | None = None,
        yaw_rad: float | None = None,
    ) -> Objective:
        return cls(
            ControlMode.GOTO,
            reference=Reference(x_m, y_m, z_m, yaw_rad=yaw_rad),
            cruise_speed_m_s=cruise_speed_m_s,
        )


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything one control tick needs, computed once per tick by the caller."""

    t_s: float
    drone_id: int
    own: OwnState
    objective: Objective
    neighbours: tuple[Neighbour, ...] = ()
    fence: Geofence | None = None
    envelope: VelocityEnvelope = DEFAULT_ENVELOPE


@dataclass(frozen=True, slots=True)
class TaskReport:
    """One task of the tick's stack: its error sigma_d - sigma (task units) and how it fared.

    `activation` is the smooth activation in [0, 1] (1 for always-on tasks); `scale` is the factor
    the saturation applied to its contribution (1 = untouched, 0 = dropped).
    """

    name: str
    dim: int
    error: tuple[float, ...]
    activation: float
    scale: float


@dataclass(frozen=True, slots=True)
class Diagnostics:
    """The per-tick record for logs and plots. `tasks` is in priority order, highest first."""

    t_s: float
    mode: ControlMode
    tasks: tuple[TaskReport, ...]
    command: VelocityEnu
    saturated: bool
    collision_ids: tuple[int, ...]
    faults: tuple[str, ...]
    fault_count: int


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """The controller's answer for one tick.

    `gimbal_pitch_rad`: the camera pitch (negative below the horizon) that aims the camera at the
    target in ORBIT and RING, None in the other modes (camera along the heading, as in the paper).
    """

    command: VelocityEnu
    gimbal_pitch_rad: float | None
    diagnostics: Diagnostics
