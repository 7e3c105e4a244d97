"""The vehicle's motion: the paper's point model p_dot = u, made physical enough to fly against.

Pure and steppable (no I/O, no clock): `Kinematics.step(command, dt_s, motors_on)` advances the
state by `dt_s` seconds of simulated time. Everything is in the vehicle's own local NED frame
(north_m, east_m, down_m about its home; the ground is down_m = 0) with yaw in radians clockwise
from north, as MAVLink reports it.

Model:
- The commanded velocity (a velocity target, or a proportional pull towards a position target,
  slowed so the vehicle can stop at it) is clipped to the horizontal and vertical speed limits.
- The velocity follows it through a response model, one per autopilot (docs/stub.md, "Velocity
  response", for the figures and their sources):
  `ShapedResponse` (ArduCopter): the target velocity is shaped by the position controller's
  jerk-limited kinematic path (acceleration WPNAV_ACCEL, jerk PSC_JERK_XY; vertically
  WPNAV_ACCEL_Z, PSC_JERK_Z), which the vehicle then tracks with a small lag;
  `PidResponse` (PX4): the velocity controller's PID (MPC_XY_VEL_P/I/D_ACC, MPC_Z_VEL_P/I/D_ACC)
  commands an acceleration, limited by the tilt (MPC_TILTMAX_AIR), reached with a thrust lag,
  against the linear drag of PX4 SITL's SIH airframe (SIH_KDV / SIH_MASS).
  Without one (`response=None`): a first-order lag with time constant `velocity_tau_s`, the
  change per step clipped to `max_accel_m_s2`. The yaw rate is a first-order lag limited to
  `max_yaw_rate_rad_s`.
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
    offboard: the target came from a SET_POSITION_TARGET_* setpoint (PX4 flies those through
    its velocity controller directly, its own modes through a smoothed trajectory).
    """

    velocity_ned_m_s: Vec3 | None = None
    position_ned_m: Vec3 | None = None
    speed_xy_m_s: float | None = None
    speed_down_m_s: float | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    offboard: bool = False  # a companion's setpoint (OFFBOARD/GUIDED), not an autopilot mode's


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


@dataclass(frozen=True, slots=True)
class ShapedResponse:
    """ArduCopter GUIDED velocity: AC_PosControl's jerk-limited shaping, then a tracking lag."""

    accel_xy_m_s2: float = 2.5  # WPNAV_ACCEL 250 cm/s/s
    jerk_xy_m_s3: float = 5.0  # PSC_JERK_XY
    accel_z_m_s2: float = 1.0  # WPNAV_ACCEL_Z 100 cm/s/s
    jerk_z_m_s3: float = 5.0  # PSC_JERK_Z
    lag_s: float = 0.1  # the vehicle's tracking of the shaped target (fit to SITL)

    def __post_init__(self) -> None:
        _check_positive(self)

    @property
    def braking_m_s2(self) -> float:
        return self.accel_xy_m_s2


@dataclass(frozen=True, slots=True)
class PidResponse:
    """PX4 offboard velocity: the velocity PID commands an acceleration against drag."""

    p_xy_1_s: float = 1.8  # MPC_XY_VEL_P_ACC
    i_xy_1_s2: float = 0.4  # MPC_XY_VEL_I_ACC
    d_xy: float = 0.2  # MPC_XY_VEL_D_ACC (on the measured acceleration)
    p_z_1_s: float = 4.0  # MPC_Z_VEL_P_ACC
    i_z_1_s2: float = 2.0  # MPC_Z_VEL_I_ACC
    d_z: float = 0.0  # MPC_Z_VEL_D_ACC
    max_accel_xy_m_s2: float = 9.81  # g tan(MPC_TILTMAX_AIR 45 deg)
    max_accel_z_m_s2: float = 9.81  # thrust margin (not a PX4 parameter)
    drag_1_s: float = 1.0  # SIH_KDV 1.0 N/(m/s) / SIH_MASS 1.0 kg
    thrust_lag_s: float = 0.1  # attitude and thrust response (not a PX4 parameter)

    def __post_init__(self) -> None:
        _check_positive(self, zero_ok=("d_xy", "d_z", "i_xy_1_s2", "i_z_1_s2", "drag_1_s"))

    @property
    def braking_m_s2(self) -> float:
        return min(self.max_accel_xy_m_s2, 3.0)


Response = ShapedResponse | PidResponse


def _check_positive(obj: object, zero_ok: tuple[str, ...] = ()) -> None:
    for name in obj.__dataclass_fields__:  # type: ignore[attr-defined]
        value = getattr(obj, name)
        ok = value >= 0.0 if name in zero_ok else value > 0.0
        if not (math.isfinite(value) and ok):
            raise ValueError(f"response figure {name} must be finite and > 0, got {value}")


def sqrt_controller(error: float, gain: float, second_order_limit: float, dt_s: float) -> float:
    """A correction that is `gain * error` near zero and grows as the square root beyond, so that
    closing `error` never needs more than `second_order_limit` of its derivative (the shape of
    ArduPilot's AP_Math sqrt_controller); never more than closes the error within dt_s."""
    linear_m = second_order_limit / (gain * gain)
    magnitude = abs(error)
    if magnitude > linear_m:
        out = math.sqrt(2.0 * second_order_limit * (magnitude - linear_m / 2.0))
    else:
        out = gain * magnitude
    if dt_s > 0.0:
        out = min(out, magnitude / dt_s)
    return math.copysign(out, error)


@dataclass(slots=True)
class _ResponseState:
    """The controller's internal state (shaped target and its acceleration; PID integrals;
    achieved acceleration), NED."""

    shaped_v: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    shaped_a: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    integral: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    accel: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def reset(self, velocity: Vec3) -> None:
        self.shaped_v = list(velocity)
        self.shaped_a = [0.0, 0.0, 0.0]
        self.integral = [0.0, 0.0, 0.0]
        self.accel = [0.0, 0.0, 0.0]


def _shape_axis_group(resp_v: list[float], resp_a: list[float], want: tuple[float, ...],
                      want_accel: tuple[float, ...], axes: tuple[int, ...], accel_max: float,
                      jerk_max: float, dt_s: float) -> None:
    """Move the shaped velocity on `axes` towards `want` on a jerk-limited path (as a vector),
    with `want_accel` (the target's own rate of change) fed forward, the total acceleration
    limited to accel_max (as AP_Math shape_vel_accel with an acceleration input)."""
    err = [want[i] - resp_v[a] for i, a in enumerate(axes)]
    err_norm = math.sqrt(sum(e * e for e in err))
    if err_norm > 1e-12:
        mag = min(accel_max, sqrt_controller(err_norm, jerk_max / accel_max, jerk_max, 0.0))
        target = [e / err_norm * mag for e in err]
    else:
        target = [0.0 for _ in err]
    target = [t + f for t, f in zip(target, want_accel, strict=True)]
    t_norm = math.sqrt(sum(t * t for t in target))
    if t_norm > accel_max:
        target = [t * accel_max / t_norm for t in target]
    da = [t - resp_a[a] for t, a in zip(target, axes, strict=True)]
    da_norm = math.sqrt(sum(d * d for d in da))
    da_max = jerk_max * dt_s
    if da_norm > da_max:
        da = [d * da_max / da_norm for d in da]
    for d, a in zip(da, axes, strict=True):
        resp_a[a] += d
        resp_v[a] += resp_a[a] * dt_s


def _stoppable_speed(distance_m: float, brake_m_s2: float, lead_s: float) -> float:
    """The speed from which the vehicle stops within distance_m: v * lead_s + v^2 / (2 brake)
    = distance_m."""
    if lead_s <= 0.0:
        return math.sqrt(2.0 * brake_m_s2 * distance_m)
    k = brake_m_s2 * lead_s
    return -k + math.sqrt(k * k + 2.0 * brake_m_s2 * distance_m)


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
        response: Response | None = None,
        auto_response: Response | None = None,
    ) -> None:
        self.limits = limits or KinematicLimits()
        self.wind = wind
        self.state = state or VehicleState()
        self.response = response  # for offboard setpoints (and everything without the next)
        self.auto_response = auto_response  # for the autopilot's own modes and holds
        self._active: Response | None = None
        self._prev_want: Vec3 | None = None
        self._rs = _ResponseState()
        self._rs.reset(self.state.velocity_ned_m_s)

    def braking_m_s2(self) -> tuple[float, float]:
        """The deceleration (horizontal, vertical) a position target plans its approach with."""
        r = self.auto_response or self.response
        if isinstance(r, ShapedResponse):
            return r.accel_xy_m_s2, r.accel_z_m_s2
        if isinstance(r, PidResponse):
            return r.braking_m_s2, r.braking_m_s2
        return self.limits.max_accel_m_s2, self.limits.max_accel_m_s2

    def braking_lead_s(self) -> float:
        """The time the response takes to brake fully (its lag, the jerk ramp and the shaping's
        own lag behind a changing target, 1 / (jerk / accel)), s."""
        r = self.auto_response or self.response
        if isinstance(r, ShapedResponse):
            return r.lag_s + 0.5 * max(r.accel_xy_m_s2 / r.jerk_xy_m_s3,
                                       r.accel_z_m_s2 / r.jerk_z_m_s3)
        if isinstance(r, PidResponse):
            return r.thrust_lag_s
        return 0.0

    def stopping_lead_s(self, speed_m_s: float) -> float:
        """How far ahead (in seconds of the current velocity) the vehicle comes to rest."""
        r = self.auto_response or self.response
        if isinstance(r, ShapedResponse):
            return r.lag_s + r.accel_xy_m_s2 / (2.0 * r.jerk_xy_m_s3) + speed_m_s / (
                2.0 * r.accel_xy_m_s2)
        if isinstance(r, PidResponse):
            return r.thrust_lag_s + 1.0 / (r.p_xy_1_s + r.drag_1_s)
        return self.limits.velocity_tau_s + speed_m_s / (2.0 * self.limits.max_accel_m_s2)

    def rest_offset_m(self, max_s: float = 20.0, dt_s: float = MAX_SUBSTEP_S) -> Vec3 | None:
        """Where (NED offset from here) the response model brings the vehicle to rest if it is
        commanded to stop now (None without a response model): the braking is simulated on a
        copy of the controller's state, without wind."""
        r = self.auto_response or self.response
        if r is None:
            return None
        saved_state, saved_rs = self.state, self._rs
        if r is self._active:
            self._rs = _ResponseState(list(saved_rs.shaped_v), list(saved_rs.shaped_a),
                                      list(saved_rs.integral), list(saved_rs.accel))
        else:  # the hold's controller takes over from the motion
            self._rs = _ResponseState()
            self._rs.reset(self.state.velocity_ned_m_s)
        offset = [0.0, 0.0, 0.0]
        try:
            for _ in range(round(max_s / dt_s)):
                vel = self._respond(r, (0.0, 0.0, 0.0), dt_s)
                offset = [o + vi * dt_s for o, vi in zip(offset, vel, strict=True)]
                self.state = replace(self.state, vn_m_s=vel[0], ve_m_s=vel[1], vd_m_s=vel[2])
                if max(abs(x) for x in vel) < 0.01 and max(abs(a) for a in self._rs.accel
                                                            + self._rs.shaped_a) < 0.05:
                    break
        finally:
            self.state, self._rs = saved_state, saved_rs
        return (offset[0], offset[1], offset[2])

    def _response_for(self, command: MotionCommand) -> Response | None:
        if command.offboard or self.auto_response is None:
            return self.response
        return self.auto_response

    def _respond(self, r: Response, want: Vec3, dt_s: float,
                 want_accel: Vec3 = (0.0, 0.0, 0.0)) -> Vec3:
        """The velocity after dt_s of the response model towards `want` (no wind, in the air)."""
        s = self.state
        v = s.velocity_ned_m_s
        rs = self._rs
        if isinstance(r, ShapedResponse):
            _shape_axis_group(rs.shaped_v, rs.shaped_a, want[:2], want_accel[:2], (0, 1),
                              r.accel_xy_m_s2, r.jerk_xy_m_s3, dt_s)
            _shape_axis_group(rs.shaped_v, rs.shaped_a, want[2:], want_accel[2:], (2,),
                              r.accel_z_m_s2, r.jerk_z_m_s3, dt_s)
            alpha = 1.0 - math.exp(-dt_s / r.lag_s)
            vn, ve, vd = (vi + (t - vi) * alpha for vi, t in zip(v, rs.shaped_v, strict=True))
            return (vn, ve, vd)
        assert isinstance(r, PidResponse)
        gains = ((r.p_xy_1_s, r.i_xy_1_s2, r.d_xy),) * 2 + ((r.p_z_1_s, r.i_z_1_s2, r.d_z),)
        setpoint = [0.0, 0.0, 0.0]
        for axis in range(3):
            kp, ki, kd = gains[axis]
            err = want[axis] - v[axis]
            rs.integral[axis] += err * dt_s
            setpoint[axis] = kp * err + ki * rs.integral[axis] - kd * rs.accel[axis]
        # the tilt limits the horizontal acceleration (as a vector); anti-windup: the integral
        # does not grow while the output saturates
        norm_xy = math.hypot(setpoint[0], setpoint[1])
        if norm_xy > r.max_accel_xy_m_s2:
            k = r.max_accel_xy_m_s2 / norm_xy
            setpoint[0] *= k
            setpoint[1] *= k
            for axis in (0, 1):
                rs.integral[axis] -= (want[axis] - v[axis]) * dt_s
        if abs(setpoint[2]) > r.max_accel_z_m_s2:
            setpoint[2] = math.copysign(r.max_accel_z_m_s2, setpoint[2])
            rs.integral[2] -= (want[2] - v[2]) * dt_s
        beta = 1.0 - math.exp(-dt_s / r.thrust_lag_s)
        out = []
        for axis in range(3):
            rs.accel[axis] += (setpoint[axis] - rs.accel[axis]) * beta
            out.append(v[axis] + (rs.accel[axis] - r.drag_1_s * v[axis]) * dt_s)
        return (out[0], out[1], out[2])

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
            brake_xy, brake_z = self.braking_m_s2()
            lead_s = self.braking_lead_s()
            stop_xy = _stoppable_speed(dist_xy, 0.5 * brake_xy, lead_s)
            cap_xy = min(stop_xy, command.speed_xy_m_s or lim.max_speed_xy_m_s)
            vn, ve = _clip_norm_xy(vn, ve, cap_xy)
            stop_z = _stoppable_speed(abs(dd), 0.5 * brake_z, lead_s)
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
            self._rs.reset((0.0, 0.0, 0.0))
            if self.wind is not None:
                self.wind.step(dt_s)
            return
        response = self._response_for(command) if motors_on else None
        if response is not self._active:
            self._rs.reset(s.velocity_ned_m_s)  # a new controller starts from the motion
            self._active = response
            self._prev_want = None
        if response is not None:
            # a velocity derived from a position target changes as the vehicle closes in: its
            # rate of change is fed forward (AC_PosControl shapes position targets so)
            want_accel: Vec3 = (0.0, 0.0, 0.0)
            derived = command.velocity_ned_m_s is None and command.position_ned_m is not None
            if derived and self._prev_want is not None and dt_s > 0.0:
                fn, fe, fd = ((w - p) / dt_s for w, p in zip(want, self._prev_want, strict=True))
                want_accel = (fn, fe, fd)
            self._prev_want = want if derived else None
            vn, ve, vd = self._respond(response, want, dt_s, want_accel)
        else:
            alpha = 1.0 - math.exp(-dt_s / lim.velocity_tau_s)
            dvn, dve, dvd = ((w - v) * alpha
                             for w, v in zip(want, s.velocity_ned_m_s, strict=True))
            dv_norm = math.sqrt(dvn * dvn + dve * dve + dvd * dvd)
            dv_max = lim.max_accel_m_s2 * dt_s if motors_on else 9.81 * dt_s
            if dv_norm > dv_max:
                k = dv_max / dv_norm
                dvn, dve, dvd = dvn * k, dve * k, dvd * k
            vn, ve, vd = s.vn_m_s + dvn, s.ve_m_s + dve, s.vd_m_s + dvd
            self._rs.reset((vn, ve, vd))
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
