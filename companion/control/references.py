"""Reference generators the mission layer may use: w(t) and w_dot(t) as numbers."""

from __future__ import annotations

import math

from companion.control.types import Reference


def orbit_reference(
    centre_x_m: float,
    centre_y_m: float,
    altitude_m: float,
    radius_m: float,
    omega_rad_s: float,
    t_s: float,
    t0_s: float = 0.0,
    phase0_rad: float = 0.0,
) -> Reference:
    """The point on the circle at t: phase phase0 + omega (t - t0), CCW for omega > 0.

    w = c + R [cos phi, sin phi, 0] at z = altitude, w_dot = R omega [-sin phi, cos phi, 0].
    Start an orbit where the drone is with phase0 = its bearing from the centre at t0.
    The paper's Phase 2: omega = 5 deg/s, i.e. `math.radians(5.0)`.
    """
    phi = phase0_rad + omega_rad_s * (t_s - t0_s)
    c, s = math.cos(phi), math.sin(phi)
    return Reference(
        x_m=centre_x_m + radius_m * c,
        y_m=centre_y_m + radius_m * s,
        z_m=altitude_m,
        vx_m_s=-radius_m * omega_rad_s * s,
        vy_m_s=radius_m * omega_rad_s * c,
        vz_m_s=0.0,
    )
