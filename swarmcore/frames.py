"""NED <-> ENU conversions: the only place in the project where axes are swapped.

Inside the project everything is in the mission ENU frame (x east, y north, z up; yaw psi
counter-clockwise from +x, radians). MAVLink's local frames are NED (x north, y east, z down;
yaw clockwise from north).
"""

from __future__ import annotations

import math


def enu_to_ned(x_e: float, y_n: float, z_u: float) -> tuple[float, float, float]:
    """An ENU vector (position or velocity) as NED: (north, east, down)."""
    return (y_n, x_e, -z_u)


def ned_to_enu(x_n: float, y_e: float, z_d: float) -> tuple[float, float, float]:
    """A NED vector (position or velocity) as ENU: (east, north, up)."""
    return (y_e, x_n, -z_d)


def wrap_pi(angle_rad: float) -> float:
    """The angle wrapped into [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def yaw_enu_to_ned(psi_enu_rad: float) -> float:
    """ENU yaw (CCW from east) as NED yaw (CW from north), wrapped to [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - psi_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw (CW from north) as ENU yaw (CCW from east), wrapped to [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def yaw_rate_enu_to_ned(omega_enu_rad_s: float) -> float:
    """A yaw rate about ENU up as a yaw rate about NED down."""
    return -omega_enu_rad_s


def yaw_rate_ned_to_enu(yaw_rate_ned_rad_s: float) -> float:
    """A yaw rate about NED down as a yaw rate about ENU up."""
    return -yaw_rate_ned_rad_s


def command_enu_to_ned(
    vx_e_m_s: float, vy_n_m_s: float, vz_u_m_s: float, omega_rad_s: float
) -> tuple[float, float, float, float]:
    """The controller's u = [vx, vy, vz, omega] (ENU) as a NED velocity + yaw-rate setpoint."""
    n, e, d = enu_to_ned(vx_e_m_s, vy_n_m_s, vz_u_m_s)
    return (n, e, d, yaw_rate_enu_to_ned(omega_rad_s))


def command_ned_to_enu(
    vn_m_s: float, ve_m_s: float, vd_m_s: float, yaw_rate_ned_rad_s: float
) -> tuple[float, float, float, float]:
    """A NED velocity + yaw-rate setpoint as the ENU u = [vx, vy, vz, omega]."""
    x, y, z = ned_to_enu(vn_m_s, ve_m_s, vd_m_s)
    return (x, y, z, yaw_rate_ned_to_enu(yaw_rate_ned_rad_s))
