"""The mission state machine's data: configuration, state, per-tick inputs, outputs, actions.

Everything here is immutable. The transition function (`companion.mission.machine.step`) reads
a `MissionState` and one tick's `MissionInputs` and returns the next state and a
`MissionOutput`: the control `Objective` (mode and parameters, `companion.control.types`), where
the camera aims, and actions as data (alerts to publish, vehicle requests, events to log).
Frames: mission ENU, metres, radians; times in the injected clock's seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

from companion.control.fence import PolygonArea
from companion.control.types import Objective, OwnState
from companion.perception.camera import CameraModel
from companion.perception.detector import Detection
from swarmcore.plan import MissionParameters
from swarmcore.wire import CommandKind, DroneState, MissionCommand, MissionStart, Phase, TargetAlert

Vec3 = tuple[float, float, float]
Pose = tuple[float, float, float, float]
PoseRate = tuple[float, float, float, float]


class PatrolTrajectory(Protocol):
    """What the mission needs of the plan's trajectory (`swarmcore.plan.Trajectory` is one)."""

    @property
    def start_time_s(self) -> float: ...

    @property
    def end_time_s(self) -> float: ...

    def sample(self, t_s: float) -> tuple[Pose, PoseRate]: ...


class TeammateLostPolicy(StrEnum):
    CONTINUE = "continue"  # note it, re-form any ring without it, keep flying the mission
    RETURN = "return"  # note it and return home


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """Parameters of the mission logic; defaults are the paper's where it gives them."""

    drone_id: int
    camera: CameraModel = field(default_factory=CameraModel)
    frame_rate_hz: float = 10.0
    confirmation_frames: int = 5  # m: successive frames in view that trigger Phase 2
    association_radius_m: float = 6.0  # detections this close are the same target
    orbit_radius_m: float = 10.0
    orbit_rate_rad_s: float = math.radians(5.0)
    inspect_turn_rad: float = 2.0 * math.pi  # Phase 2 lasts this much of a turn
    confirm_ratio: float = 0.5  # share of frames (target in view) with a matching detection
    min_confirm_views: int = 10
    recruit_distance_m: float = 300.0
    sigma_ca_m: float = 10.0
    ring_radius_m: float | None = None  # None: control.formation.default_ring_radius_m
    ring_tolerance_m: float = 2.0  # |distance to target - R| on the ring
    ring_gap_tolerance_rad: float = math.radians(15.0)  # |gap - 2 pi / n| between neighbours
    identify_hold_s: float = 10.0  # ring held in view from all its angles this long
    identify_timeout_s: float = 180.0  # give up the ring (target stays confirmed) after this
    alert_repeat_s: float = 5.0  # the ring's owner repeats CONFIRMED this often
    takeoff_tolerance_m: float = 1.0
    takeoff_timeout_s: float = 90.0
    rejoin_tolerance_m: float = 2.0  # resume w(t) once this close to where it left it ...
    rejoin_speed_m_s: float = 1.0  # ... and settled there (horizontal speed at most this)
    rejoin_ramp_s: float = 4.0  # the patrol clock's rate eases from 0 to 1 over this (5 m/s
    # lanes: the reference accelerates at 1.25 m/s^2, about the plan's 1 m/s^2 at lane ends)
    home_tolerance_m: float = 2.0
    return_battery_frac: float = 0.25  # fallback only: no measured drain (no current, capacity)
    land_battery_frac: float = 0.12  # critical: land where it is (backstop)
    reserve_frac: float = 0.2  # of a full pack, left on landing home (the energy rule)
    return_speed_m_s: float = 5.0  # RETURN's GOTO cruise (ControllerParams.goto_cruise_speed_m_s)
    land_speed_m_s: float = 0.5  # the autopilot's final descent (ArduCopter LAND_SPEED)
    energy_margin_frac: float = 0.25  # on the time home
    resume_battery_frac: float = 0.9  # after a swap: fresh enough on the ground to resume
    await_swap: bool = True  # an energy landing waits for a swap (False: landed, as before)
    coverage_end_s: float | None = None  # tau where the coverage part ends (the plan's
    # patrol_window_s): an energy return after it has only the transit home left, no swap
    sortie_ends_s: tuple[float, ...] = ()  # taus where a planned sortie ends (the plan's
    # `sorties`, all but the last): the drone flies home there and waits for a swap
    keep_in: PolygonArea | None = None
    keep_in_margin_m: float = 0.0  # breach when further than this outside keep_in
    link_resume_s: float = 30.0  # link back within this: resume; later: return
    wait_for_start: bool = False  # wait for a MissionStart command before taking off
    on_teammate_lost: TeammateLostPolicy = TeammateLostPolicy.CONTINUE

    def __post_init__(self) -> None:
        positive = {
            "frame_rate_hz": self.frame_rate_hz,
            "association_radius_m": self.association_radius_m,
            "orbit_radius_m": self.orbit_radius_m,
            "orbit_rate_rad_s": self.orbit_rate_rad_s,
            "inspect_turn_rad": self.inspect_turn_rad,
            "recruit_distance_m": self.recruit_distance_m,
            "sigma_ca_m": self.sigma_ca_m,
            "ring_tolerance_m": self.ring_tolerance_m,
            "identify_hold_s": self.identify_hold_s,
            "identify_timeout_s": self.identify_timeout_s,
            "alert_repeat_s": self.alert_repeat_s,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"MissionConfig.{name} must be > 0, got {value}")
        if self.confirmation_frames < 1:
            raise ValueError("MissionConfig.confirmation_frames must be >= 1")
        if not 0.0 < self.confirm_ratio <= 1.0:
            raise ValueError("MissionConfig.confirm_ratio must be in (0, 1]")
        if not 0.0 <= self.land_battery_frac <= self.return_battery_frac <= 1.0:
            raise ValueError("need 0 <= land_battery_frac <= return_battery_frac <= 1")
        if not 0.0 <= self.reserve_frac < 1.0:
            raise ValueError(f"MissionConfig.reserve_frac must be in [0, 1): {self.reserve_frac}")
        if not 0.0 < self.resume_battery_frac <= 1.0:
            raise ValueError("MissionConfig.resume_battery_frac must be in (0, 1]")
        for name in ("return_speed_m_s", "land_speed_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"MissionConfig.{name} must be > 0, got {value}")
        if not (math.isfinite(self.rejoin_speed_m_s) and self.rejoin_speed_m_s > 0.0):
            raise ValueError("MissionConfig.rejoin_speed_m_s must be > 0")
        if not (math.isfinite(self.rejoin_ramp_s) and self.rejoin_ramp_s >= 0.0):
            raise ValueError("MissionConfig.rejoin_ramp_s must be >= 0")
        if not (math.isfinite(self.energy_margin_frac) and self.energy_margin_frac >= 0.0):
            raise ValueError("MissionConfig.energy_margin_frac must be >= 0")

    @classmethod
    def from_plan(
        cls, parameters: MissionParameters, drone_id: int, **overrides: Any
    ) -> MissionConfig:
        """The plan's mission parameters (camera, m, orbit, recruit distance, ring, sigma_CA),
        then `overrides` (any field of this class, e.g. keep_in=...)."""
        fields: dict[str, Any] = {
            "camera": CameraModel.from_degrees(
                parameters.camera_fov_deg, parameters.gimbal_pitch_deg
            ),
            "frame_rate_hz": parameters.camera_frame_rate_hz,
            "confirmation_frames": parameters.confirmation_frames,
            "orbit_radius_m": parameters.orbit_radius_m,
            "orbit_rate_rad_s": math.radians(parameters.orbit_rate_deg_s),
            "recruit_distance_m": parameters.recruit_distance_m,
            "sigma_ca_m": parameters.sigma_ca_m,
            "ring_radius_m": parameters.ring_radius_m,
        }
        fields.update(overrides)
        return cls(drone_id=drone_id, **fields)


class VehicleRequest(StrEnum):
    """What the mission asks of the vehicle adapter (beyond the setpoints)."""

    LAND = "land"  # the autopilot's land mode, where it is


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    link_ok: bool = True  # the MAVLink link to the autopilot is up
    ready: bool = False  # position estimate and health good enough to arm
    airborne: bool = False  # in the air (False: on the ground, landed or never took off)
    in_control: bool = True  # the vehicle follows our setpoints (False: its failsafe, a pilot)


@dataclass(frozen=True, slots=True)
class MissionInputs:
    """One tick's inputs. `detections` is None when no camera frame arrived this tick."""

    t_s: float
    own: OwnState | None = None
    battery_frac: float | None = None
    drain_frac_per_s: float | None = None  # measured drain (companion.energy); None: unknown
    vehicle: VehicleStatus = VehicleStatus()
    patrol: PatrolTrajectory | None = None  # None while there is no plan
    peers: Mapping[int, DroneState] = field(default_factory=dict)  # fresh teammates only
    detections: tuple[Detection, ...] | None = None
    alerts: tuple[TargetAlert, ...] = ()
    commands: tuple[MissionStart | MissionCommand, ...] = ()
    lost_teammates: tuple[int, ...] = ()  # vanished (liveliness) or stale since the last tick
    wall_unix_s: float | None = None  # UTC now, for MissionStart's start time


class TargetStatus(StrEnum):
    SUSPECTED = "suspected"
    CONFIRMED = "confirmed"
    IDENTIFIED = "identified"
    DISMISSED = "dismissed"


@dataclass(frozen=True, slots=True)
class TargetRecord:
    """What this drone knows of one target (all the ids it was given map to `target_id`)."""

    target_id: str
    x_m: float
    y_m: float
    z_m: float
    status: TargetStatus
    detector: int
    aliases: frozenset[str] = frozenset()
    ring_radius_m: float | None = None
    pending: bool = False  # suspected by this drone while busy: to inspect next
    dismissed_by_me: bool = False
    abandoned: bool = False  # this drone gave up its ring (timeout): it does not rejoin
    orphaned: bool = False  # suspected by a teammate since lost: anyone may inspect it again

    @property
    def ids(self) -> frozenset[str]:
        return self.aliases | {self.target_id}


@dataclass(frozen=True, slots=True)
class Candidate:
    """Detections followed over successive frames (running mean position)."""

    x_m: float
    y_m: float
    z_m: float
    frames: int
    confidence: float


@dataclass(frozen=True, slots=True)
class PatrolClock:
    """The patrol's mission time tau: frozen at `tau_paused_s` while paused; running again
    from `running_since_s`, with its rate eased from 0 to 1 over `ramp_s`.

    After a pause the drone first flies back to w(tau_paused) and settles there (rejoining),
    then the clock runs again from tau_paused. The ramp makes the reference w(tau(t)) leave
    the drone from rest (its velocity w_dot(tau) x the rate, `rate`) instead of at the lane's
    speed: a vehicle that responds within a second or so would otherwise lag and then
    overshoot it by metres. tau(t) = tau_paused + e^2 / (2 ramp) for the elapsed time
    e < ramp, then tau_paused + e - ramp / 2: the same path, flown slower at first.
    """

    tau_paused_s: float
    running_since_s: float | None = None  # None: paused (or rejoining)
    ramp_s: float = 0.0

    def tau_s(self, t_s: float) -> float:
        if self.running_since_s is None:
            return self.tau_paused_s
        elapsed_s = max(0.0, t_s - self.running_since_s)
        if elapsed_s < self.ramp_s:
            return self.tau_paused_s + elapsed_s * elapsed_s / (2.0 * self.ramp_s)
        return self.tau_paused_s + elapsed_s - 0.5 * self.ramp_s

    def rate(self, t_s: float) -> float:
        """d tau / dt, in [0, 1]: 0 while paused, easing up to 1 over the ramp."""
        if self.running_since_s is None:
            return 0.0
        elapsed_s = max(0.0, t_s - self.running_since_s)
        return 1.0 if elapsed_s >= self.ramp_s else elapsed_s / self.ramp_s

    def pause(self, t_s: float) -> PatrolClock:
        return PatrolClock(self.tau_s(t_s))

    def run_from(self, t_s: float, ramp_s: float = 0.0) -> PatrolClock:
        return PatrolClock(self.tau_paused_s, t_s, ramp_s)

    @property
    def running(self) -> bool:
        return self.running_since_s is not None


@dataclass(frozen=True, slots=True)
class Inspection:
    """Phase 2: the orbit around a suspected target and the views collected."""

    target_id: str
    centre: Vec3
    altitude_m: float
    start_s: float
    phase0_rad: float
    views: int = 0  # frames with the estimate in view
    hits: int = 0  # of those, frames with a matching detection
    sum_x_m: float = 0.0
    sum_y_m: float = 0.0


@dataclass(frozen=True, slots=True)
class Identification:
    """Phase 3: on the ring around a confirmed target."""

    target_id: str
    centre: Vec3
    radius_m: float
    altitude_m: float
    owner: bool  # this drone confirmed it (it repeats the alert)
    start_s: float
    held_since_s: float | None = None
    last_alert_s: float = -math.inf


@dataclass(frozen=True, slots=True)
class MissionState:
    phase: Phase = Phase.WAIT
    since_s: float = 0.0
    home: Vec3 | None = None
    patrol_clock: PatrolClock | None = None
    targets: tuple[TargetRecord, ...] = ()
    candidates: tuple[Candidate, ...] = ()
    inspection: Inspection | None = None
    identification: Identification | None = None
    next_serial: int = 1
    start_at_unix_s: float | None = None
    link_lost_s: float | None = None
    before_link_loss: MissionState | None = None
    reason: str = ""  # why the current phase was entered (failsafes, commands)
    held_command: CommandKind | None = None  # an operator command received while link lost
    swap_after_landing: bool = False  # returned (or landed) on energy: AWAIT_SWAP once down
    patrol_done: bool = False  # the patrol reached the trajectory's end


@dataclass(frozen=True, slots=True)
class PublishAlert:
    alert: TargetAlert


@dataclass(frozen=True, slots=True)
class RequestVehicle:
    request: VehicleRequest


@dataclass(frozen=True, slots=True)
class LogEvent:
    """Something worth a line in the flight log: phase changes, targets, failsafes."""

    kind: str
    detail: str


@dataclass(frozen=True, slots=True)
class PhaseChange:
    """The machine entered `phase` from `previous` (one per transition, several per tick)."""

    previous: Phase
    phase: Phase
    reason: str


Action = PublishAlert | RequestVehicle | LogEvent | PhaseChange


@dataclass(frozen=True, slots=True)
class MissionOutput:
    """What the rest of the agent should do this tick.

    `objective` None: no setpoints of ours (on the ground, or the autopilot lands / has the
    vehicle). `camera_target` None: camera along the direction of travel (patrol).
    """

    phase: Phase
    objective: Objective | None
    camera_target: Vec3 | None = None
    target_id: str | None = None
    patrol_time_s: float | None = None
    actions: tuple[Action, ...] = ()
