"""The vehicle's motion: the paper's point model p_dot = u, made physical enough to fly against.

Pure and steppable (no I/O, no clock): `Kinematics.step(command, dt_s, motors_on)` advances the
state by `dt_s` seconds of simulated time. Everything is in the vehicle's own local NED frame
(north_m, east_m, down_m about its home; the ground is down_m = 0) with yaw in radians clockwise
from north, as MAVLink reports it.

Model:
- The commanded velocity (a velocity target, or a proportional pull towards a position target,
  slowed so the vehicle can stop at it) is clipped to the horizontal and vertical speed limits.
- The velocity follows it as a first-order lag with time constant `velocity_tau_s`, with the
  change per step clipped to `max_accel_m_s2`; the yaw rate likewise to `max_yaw_rate_rad_s`.
- Ground contact: the vehicle cannot go below down_m = 0; on the ground it does not slide and
  leaves only when commanded up with the motors on. With the motors off it falls (at most at
  `fall_speed_m_s`) and stays on the ground.
- Optional wind: a seeded Ornstein-Uhlenbeck gust about a mean wind, added to p_dot in the air.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

from swarmcore.frames import wrap_pi

Vec3 = tuple[float, float, float]
ON_GROUND_TOLERANCE_M = 1e-3
LANDED_SPEED_M_S = 0.1
MAX_SUBSTEP_S = 0.02


@dataclass(frozen=True, slots=True)
class KinematicLimits:
    """Speed, acceleration and response limits (SI units)."""

    max_speed_xy_m_s: float = 12.0
    max_speed_up_m_s: float = 3.0
    max_speed_down_m_s: float = 1.5
    max_accel_m_s2: float = 4.0
    max_yaw_rate_rad_s: float = math.radians(90.0)
    velocity_tau_s: float = 0.3
    yaw_rate_tau_s: float = 0.2
    position_gain_1_s: float = 1.0
    yaw_gain_1_s: float = 2.0
    fall_speed_m_s: float = 10.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"kinematic limit {name} must be finite and > 0, got {value}")


@dataclass(frozen=True, slots=True)
class MotionCommand:
    """What the flight mode asks for. With neither velocity nor position: stop and hover.

    velocity_ned_m_s: (north, east, down) velocity target.
    position_ned_m: (north, east, down) position target (used when velocity is None).
    speed_xy_m_s: an extra horizontal speed cap for position targets (e.g. a cruise speed).
    speed_down_m_s: an extra descent speed cap (landing).
    yaw_rad: a yaw target; yaw_rate_rad_s: a yaw rate target (wins over yaw_rad).
    """

    velocity_ned_m_s: Vec3 | None = None
    position_ned_m: Vec3 | None = None
    speed_xy_m_s: float | None = None
    speed_down_m_s: float | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None


HOVER = MotionCommand()


@dataclass(frozen=True, slots=True)
class VehicleState:
    """True state in the vehicle's local NED frame."""

    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    on_ground: bool = True

    @property
    def position_ned_m(self) -> Vec3:
        return (self.north_m, self.east_m, self.down_m)

    @property
    def velocity_ned_m_s(self) -> Vec3:
        return (self.vn_m_s, self.ve_m_s, self.vd_m_s)

    @property
    def height_m(self) -> float:
        """Height above the home ground (up positive)."""
        return -self.down_m

    @property
    def landed(self) -> bool:
        speed = math.sqrt(self.vn_m_s**2 + self.ve_m_s**2 + self.vd_m_s**2)
        return self.on_ground and speed < LANDED_SPEED_M_S


@dataclass(slots=True)
class WindModel:
    """A mean wind plus a seeded Ornstein-Uhlenbeck gust per axis (NED, m/s)."""

    mean_speed_m_s: float
    seed: int
    gust_sigma_m_s: float = 0.0
    gust_tau_s: float = 5.0
    _rng: random.Random = field(init=False)
    _mean: Vec3 = field(init=False)
    _gust: list[float] = field(init=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        direction_rad = self._rng.uniform(0.0, 2.0 * math.pi)
        self._mean = (
            self.mean_speed_m_s * math.cos(direction_rad),
            self.mean_speed_m_s * math.sin(direction_rad),
            0.0,
        )
        if self.gust_sigma_m_s == 0.0:
            self.gust_sigma_m_s = 0.3 * self.mean_speed_m_s
        self._gust = [0.0, 0.0, 0.0]

    def step(self, dt_s: float) -> Vec3:
        """Advance the gusts by dt_s and return the wind velocity (north, east, down)."""
        decay = math.exp(-dt_s / self.gust_tau_s)
        spread = self.gust_sigma_m_s * math.sqrt(1.0 - decay * decay)
        for axis in range(3):
            scale = 0.3 if axis == 2 else 1.0
            self._gust[axis] = decay * self._gust[axis] + scale * spread * self._rng.gauss()
        return (
            self._mean[0] + self._gust[0],
            self._mean[1] + self._gust[1],
            self._mean[2] + self._gust[2],
        )


def _clip_norm_xy(vn: float, ve: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(vn, ve)
    if norm > limit:
        return vn * limit / norm, ve * limit / norm
    return vn, ve


class Kinematics:
    """The point-mass vehicle. `state` is the truth; `step` moves it on in simulated time."""

    def __init__(
        self,
        limits: KinematicLimits | None = None,
        wind: WindModel | None = None,
        state: VehicleState | None = None,
    ) -> None:
        self.limits = limits or KinematicLimits()
        self.wind = wind
        self.state = state or VehicleState()

    def desired_velocity(self, command: MotionCommand) -> Vec3:
        """The clipped velocity the command asks for, from the current state."""
        lim = self.limits
        s = self.state
        if command.velocity_ned_m_s is not None:
            vn, ve, vd = command.velocity_ned_m_s
        elif command.position_ned_m is not None:
            tn, te, td = command.position_ned_m
            dn, de, dd = tn - s.north_m, te - s.east_m, td - s.down_m
            vn, ve, vd = (lim.position_gain_1_s * d for d in (dn, de, dd))
            # never faster than what still lets the vehicle stop at the target
            dist_xy = math.hypot(dn, de)
            stop_xy = math.sqrt(2.0 * lim.max_accel_m_s2 * 0.5 * dist_xy)
            cap_xy = min(stop_xy, command.speed_xy_m_s or lim.max_speed_xy_m_s)
            vn, ve = _clip_norm_xy(vn, ve, cap_xy)
            stop_z = math.sqrt(2.0 * lim.max_accel_m_s2 * 0.5 * abs(dd))
            vd = max(-stop_z, min(stop_z, vd))
        else:
            vn = ve = vd = 0.0
        vn, ve = _clip_norm_xy(vn, ve, lim.max_speed_xy_m_s)
        if command.velocity_ned_m_s is not None and command.speed_xy_m_s is not None:
            vn, ve = _clip_norm_xy(vn, ve, command.speed_xy_m_s)
        down_cap = lim.max_speed_down_m_s
        if command.speed_down_m_s is not None:
            down_cap = min(down_cap, command.speed_down_m_s)
        vd = max(-lim.max_speed_up_m_s, min(down_cap, vd))
        return (vn, ve, vd)

    def desired_yaw_rate(self, command: MotionCommand) -> float:
        lim = self.limits
        if command.yaw_rate_rad_s is not None:
            rate = command.yaw_rate_rad_s
        elif command.yaw_rad is not None:
            rate = lim.yaw_gain_1_s * wrap_pi(command.yaw_rad - self.state.yaw_rad)
        else:
            rate = 0.0
        return max(-lim.max_yaw_rate_rad_s, min(lim.max_yaw_rate_rad_s, rate))

    def step(self, command: MotionCommand, dt_s: float, motors_on: bool) -> VehicleState:
        """Advance by dt_s seconds (split into substeps of at most MAX_SUBSTEP_S)."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        remaining = dt_s
        while remaining > 1e-12:
            h = min(remaining, MAX_SUBSTEP_S)
            self._substep(command, h, motors_on)
            remaining -= h
        return self.state

    def _substep(self, command: MotionCommand, dt_s: float, motors_on: bool) -> None:
        lim = self.limits
        s = self.state
        if motors_on:
            want = self.desired_velocity(command)
            want_rate = self.desired_yaw_rate(command)
        else:
            want = (0.0, 0.0, lim.fall_speed_m_s)
            want_rate = 0.0
        if s.on_ground and want[2] >= 0.0:
            # resting on the ground: no sliding, no yawing
            self.state = replace(s, vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0, yaw_rate_rad_s=0.0,
                                 down_m=0.0)
            if self.wind is not None:
                self.wind.step(dt_s)
            return
        alpha = 1.0 - math.exp(-dt_s / lim.velocity_tau_s)
        dvn, dve, dvd = ((w - v) * alpha for w, v in zip(want, s.velocity_ned_m_s, strict=True))
        dv_norm = math.sqrt(dvn * dvn + dve * dve + dvd * dvd)
        dv_max = lim.max_accel_m_s2 * dt_s if motors_on else 9.81 * dt_s
        if dv_norm > dv_max:
            k = dv_max / dv_norm
            dvn, dve, dvd = dvn * k, dve * k, dvd * k
        vn, ve, vd = s.vn_m_s + dvn, s.ve_m_s + dve, s.vd_m_s + dvd
        beta = 1.0 - math.exp(-dt_s / lim.yaw_rate_tau_s)
        rate = s.yaw_rate_rad_s + (want_rate - s.yaw_rate_rad_s) * beta
        wn = we = wd = 0.0
        if self.wind is not None:
            wn, we, wd = self.wind.step(dt_s)
        north = s.north_m + (vn + wn) * dt_s
        east = s.east_m + (ve + we) * dt_s
        down = s.down_m + (vd + wd) * dt_s
        on_ground = False
        if down >= 0.0:
            down = 0.0
            vd = min(vd, 0.0)
            on_ground = vd >= -ON_GROUND_TOLERANCE_M
            if on_ground:
                vn = ve = vd = 0.0
                rate = 0.0
        self.state = VehicleState(
            north_m=north, east_m=east, down_m=down, vn_m_s=vn, ve_m_s=ve, vd_m_s=vd,
            yaw_rad=wrap_pi(s.yaw_rad + rate * dt_s), yaw_rate_rad_s=rate, on_ground=on_ground,
        )
