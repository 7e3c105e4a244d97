"""The velocity command and the velocity envelope: one type each, from the controller to the bytes.

`VelocityEnu` is the command u = [vx, vy, vz, omega] in the mission ENU frame (x east, y north,
z up; m/s) with omega the yaw rate about up (rad/s, counter-clockwise seen from above). The
controller produces it, the setpoint streamer turns it into SET_POSITION_TARGET_LOCAL_NED
(`swarmcore.frames.command_enu_to_ned`).

`VelocityEnvelope` is the largest command the vehicle may be sent. It comes from the companion's
configuration (`envelope:`), and is used twice, with one meaning: the controller saturates its
tasks against it with their priorities (a lower task is scaled before a higher one), and the
streamer clamps against it only as the last guard, which never alters a command that lies inside.

The defaults fit both autopilots' default limits in velocity control, so that the autopilot never
cuts a command the controller believed it could fly: PX4 `MPC_XY_VEL_MAX` 12 m/s,
`MPC_Z_VEL_MAX_UP` 3 m/s, `MPC_Z_VEL_MAX_DN` 1.5 m/s; ArduCopter `WPNAV_SPEED` 10 m/s,
`WPNAV_SPEED_UP` 2.5 m/s, `WPNAV_SPEED_DN` 1.5 m/s. The patrol runs at the plan's cruise speed
(5 m/s by default), leaving room above it for collision avoidance and the fence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Relative slack for rounding: a command this close to a limit counts as inside it.
_ROUNDING = 1e-9


@dataclass(frozen=True, slots=True)
class VelocityEnu:
    """A velocity command in the mission ENU frame: m/s, and the yaw rate in rad/s (CCW)."""

    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0
    omega_rad_s: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.vx_m_s, self.vy_m_s, self.vz_m_s, self.omega_rad_s)

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in self.as_tuple())


ZERO_VELOCITY = VelocityEnu()


@dataclass(frozen=True, slots=True)
class VelocityEnvelope:
    """The vehicle's velocity limits. Horizontal speed is limited as a norm (m/s), vertical
    speed up and down separately (m/s, both positive), the yaw rate symmetrically (rad/s)."""

    max_horizontal_m_s: float = 8.0
    max_up_m_s: float = 2.5
    max_down_m_s: float = 1.5
    max_yaw_rate_rad_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_horizontal_m_s", "max_up_m_s", "max_down_m_s", "max_yaw_rate_rad_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    def contains(self, command: VelocityEnu) -> bool:
        """True if `command` is finite and within every limit (up to rounding)."""
        if not command.is_finite():
            return False
        slack = 1.0 + _ROUNDING
        return (
            math.hypot(command.vx_m_s, command.vy_m_s) <= self.max_horizontal_m_s * slack
            and -self.max_down_m_s * slack <= command.vz_m_s <= self.max_up_m_s * slack
            and abs(command.omega_rad_s) <= self.max_yaw_rate_rad_s * slack
        )

    def clamp(self, command: VelocityEnu) -> VelocityEnu:
        """`command` itself if it is inside; else each component cut to its limit (horizontal
        direction kept). The command must be finite."""
        if self.contains(command):
            return command
        vx, vy, vz, omega = command.as_tuple()
        speed = math.hypot(vx, vy)
        if speed > self.max_horizontal_m_s:
            scale = self.max_horizontal_m_s / speed
            vx, vy = vx * scale, vy * scale
        vz = min(max(vz, -self.max_down_m_s), self.max_up_m_s)
        omega = min(max(omega, -self.max_yaw_rate_rad_s), self.max_yaw_rate_rad_s)
        return VelocityEnu(vx, vy, vz, omega)


DEFAULT_ENVELOPE = VelocityEnvelope()
