"""The separation collision avoidance guarantees for a pair of drones (see docs/controller.md).

Once a pair is closer than sigma_CA - ca_ramp_m the collision task is fully active at the top of
the stack (below the fence only); its commanded velocity along r is then at least the
neighbour's closing speed (the saturation scales it only when it exceeds the speed limit, which
the neighbour's own speed cannot), so the commanded closing speed is <= 0. What still brings
the drones closer is the vehicle: the closing speed at that moment (at most twice the cruise
speed) decays with the velocity response time tau, adding at most c tau, and the command acts
one tick late on neighbour data `delay_ticks` old, adding c (1 + k) dt. Hence

    d_min >= sigma_CA - ca_ramp_m - c_max (tau + (1 + k) dt),   c_max = 2 v_max.

Not covered: a drone held against the fence (above collision avoidance) by a neighbour pushing
it there, and a drone squeezed between two neighbours closing in from opposite sides (the second
collision row is dependent on the first); the closed-loop tests with 3 and 10 drones check
that the bound still holds in crossing traffic.
"""

from __future__ import annotations

from companion.control.params import ControllerParams


def pair_separation_bound_m(
    params: ControllerParams,
    speed_m_s: float,
    response_lag_s: float,
    tick_s: float,
    delay_ticks: int = 1,
) -> float:
    """The least distance two drones each flying at up to `speed_m_s` can reach (may be < 0)."""
    closing_m_s = 2.0 * speed_m_s
    return (
        params.sigma_ca_m
        - params.ca_ramp_m
        - closing_m_s * (response_lag_s + (1 + delay_ticks) * tick_s)
    )
