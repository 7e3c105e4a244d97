"""The battery as the autopilot measures it: the drain rate, and the charge the way home needs.

    monitor = EnergyState()
    monitor = update(monitor, BatteryReading(t_s, remaining_frac, current_a, consumed_mah), config)
    drain = drain_frac_per_s(monitor, config)          # share of a full battery per second, or None
    need = home_need_frac(drain, distance_m, descent_m, HomeLeg(...))   # reserve included

Pure, no I/O. The autopilot's SYS_STATUS / BATTERY_STATUS give the remaining charge (integer
percent), the current (cA) and the charge consumed since boot or since the last reset (mAh). The
drain rate is the measured current, the median of the last three readings (a single spike is
dropped) smoothed with a first-order filter of time constant `smoothing_s` (a missing,
non-finite or out-of-range reading is skipped),
divided by the pack's capacity. The capacity is `capacity_mah` when configured (the autopilot's
BATT_CAPACITY / BAT1_CAPACITY), otherwise it is inferred as ArduPilot and PX4 compute the
remaining charge from it: remaining = 1 - consumed / capacity (ArduPilot's
AP_BattMonitor_Backend::capacity_remaining_pct), once `min_span_frac` of the pack has been used,
so that the integer percent does not dominate. A fresh pack (the remaining charge jumps up, or the
consumed charge drops: MAV_CMD_BATTERY_RESET, a new battery) starts a new span; the capacity
learnt stays, it is the same airframe's parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True, slots=True)
class BatteryReading:
    """One tick's battery telemetry (None: not reported)."""

    t_s: float
    remaining_frac: float | None
    current_a: float | None = None
    consumed_mah: float | None = None


@dataclass(frozen=True, slots=True)
class EnergyConfig:
    capacity_mah: float | None = None  # None: inferred from the consumed and remaining charge
    smoothing_s: float = 10.0  # time constant of the current's first-order filter
    max_current_a: float = 300.0  # a reading above this (or below 0) is noise, skipped
    min_span_frac: float = 0.08  # share of the pack used before the capacity is inferred
    new_pack_jump_frac: float = 0.05  # remaining up by this much: a fresh pack

    def __post_init__(self) -> None:
        if self.capacity_mah is not None and not (
            math.isfinite(self.capacity_mah) and self.capacity_mah > 0.0
        ):
            raise ValueError(f"EnergyConfig.capacity_mah must be > 0, got {self.capacity_mah}")
        if not (math.isfinite(self.smoothing_s) and self.smoothing_s > 0.0):
            raise ValueError(f"EnergyConfig.smoothing_s must be > 0, got {self.smoothing_s}")


@dataclass(frozen=True, slots=True)
class EnergyState:
    current_a: float | None = None  # smoothed
    recent_a: tuple[float, ...] = ()  # the last usable raw readings (up to three)
    t_s: float | None = None  # time of the last reading folded in
    remaining_frac: float | None = None
    consumed_mah: float | None = None
    span_start_remaining_frac: float | None = None  # where this pack's span began
    span_start_consumed_mah: float | None = None
    capacity_mah: float | None = None  # inferred


def _usable(value: float | None, low: float, high: float) -> float | None:
    if value is None or not math.isfinite(value) or not low <= value <= high:
        return None
    return float(value)


def update(state: EnergyState, reading: BatteryReading, config: EnergyConfig) -> EnergyState:
    """Fold one reading in; readings out of order or unusable change nothing."""
    if state.t_s is not None and reading.t_s < state.t_s:
        return state
    remaining = _usable(reading.remaining_frac, 0.0, 1.0)
    consumed = _usable(reading.consumed_mah, 0.0, 1e7)
    current = _usable(reading.current_a, 0.0, config.max_current_a)
    fresh_pack = (
        remaining is not None
        and state.remaining_frac is not None
        and remaining - state.remaining_frac >= config.new_pack_jump_frac
    ) or (
        consumed is not None and state.consumed_mah is not None and consumed < state.consumed_mah
    )
    if fresh_pack:
        state = replace(state, span_start_remaining_frac=None, span_start_consumed_mah=None)
    smoothed, recent = state.current_a, state.recent_a
    if current is not None:
        recent = (*recent[-2:], current)
        median = sorted(recent)[len(recent) // 2]
        if smoothed is None or state.t_s is None:
            smoothed = median
        else:
            alpha = 1.0 - math.exp(-(reading.t_s - state.t_s) / config.smoothing_s)
            smoothed += alpha * (median - smoothed)
    span_r, span_c = state.span_start_remaining_frac, state.span_start_consumed_mah
    if span_r is None and remaining is not None and consumed is not None:
        span_r, span_c = remaining, consumed
    capacity = state.capacity_mah
    if (
        remaining is not None and consumed is not None and span_r is not None
        and span_c is not None and span_r - remaining >= config.min_span_frac
    ):
        capacity = (consumed - span_c) / (span_r - remaining)
    return EnergyState(
        current_a=smoothed,
        recent_a=recent,
        t_s=reading.t_s,
        remaining_frac=remaining if remaining is not None else state.remaining_frac,
        consumed_mah=consumed if consumed is not None else state.consumed_mah,
        span_start_remaining_frac=span_r,
        span_start_consumed_mah=span_c,
        capacity_mah=capacity if capacity is None or capacity > 0.0 else None,
    )


def drain_frac_per_s(state: EnergyState, config: EnergyConfig) -> float | None:
    """The share of a full pack used per second now; None while the current or the capacity is
    unknown (the mission then falls back to its fixed return level)."""
    capacity = config.capacity_mah or state.capacity_mah
    if state.current_a is None or capacity is None:
        return None
    return state.current_a * 1000.0 / SECONDS_PER_HOUR / capacity


@dataclass(frozen=True, slots=True)
class HomeLeg:
    """How the RETURN phase flies home: straight at the patrol height, then the autopilot lands,
    fast down to `slow_below_m`, slow below it (ArduCopter: WPNAV_SPEED_DN 1.5 m/s, LAND_SPEED
    0.5 m/s below LAND_ALT_LOW 10 m; PX4: MPC_Z_VEL_MAX_DN 1.5 m/s, MPC_LAND_SPEED 0.7 m/s below
    MPC_LAND_ALT1 10 m; the defaults are ArduCopter's, the slower)."""

    return_speed_m_s: float = 5.0  # the controller's GOTO cruise (ControllerParams)
    land_speed_m_s: float = 0.5  # the final descent
    margin_frac: float = 0.25  # on the time home: acceleration, wind, the estimate's error
    reserve_frac: float = 0.2  # of a full pack, left on landing
    descent_speed_m_s: float = 1.5  # the descent above slow_below_m
    slow_below_m: float = 10.0


def home_time_s(distance_m: float, descent_m: float, leg: HomeLeg) -> float:
    """Flight time home with the margin: the way along the RETURN leg, then the descent."""
    descent_m = max(0.0, descent_m)
    slow_m = min(descent_m, leg.slow_below_m)
    flight_s = max(0.0, distance_m) / leg.return_speed_m_s
    flight_s += (descent_m - slow_m) / leg.descent_speed_m_s + slow_m / leg.land_speed_m_s
    return flight_s * (1.0 + leg.margin_frac)


def home_need_frac(drain_frac_s: float, distance_m: float, descent_m: float, leg: HomeLeg) -> float:
    """Share of a full pack needed to get home and land with the reserve left."""
    return leg.reserve_frac + max(0.0, drain_frac_s) * home_time_s(distance_m, descent_m, leg)
