"""The energy monitor (companion.energy): the drain from the measured current, the capacity
inferred as the autopilots compute the remaining charge, robustness, and the need to get home."""

from __future__ import annotations

import math

import pytest

from companion.energy import (
    BatteryReading,
    EnergyConfig,
    EnergyState,
    HomeLeg,
    drain_frac_per_s,
    home_need_frac,
    home_time_s,
    update,
)

CAPACITY_MAH = 3300.0
CURRENT_A = 28.0  # ArduCopter SITL's default copter in hover and cruise


def fly(
    seconds: float,
    *,
    config: EnergyConfig,
    state: EnergyState | None = None,
    t0_s: float = 0.0,
    consumed0_mah: float = 0.0,
    current_a: float = CURRENT_A,
    every_s: float = 0.5,
    noise: dict[int, float | None] | None = None,
) -> EnergyState:
    """Readings as ArduPilot sends them: integer percent from consumed / capacity."""
    state = state or EnergyState()
    n = int(seconds / every_s)
    for i in range(n + 1):
        t_s = t0_s + i * every_s
        consumed = consumed0_mah + current_a * 1000.0 / 3600.0 * (t_s - t0_s)
        remaining = math.floor(100.0 * (1.0 - consumed / CAPACITY_MAH)) / 100.0
        measured: float | None = current_a
        if noise is not None and i in noise:
            measured = noise[i]
        state = update(state, BatteryReading(t_s, remaining, measured, consumed), config)
    return state


def test_drain_with_a_configured_capacity_is_current_over_capacity() -> None:
    config = EnergyConfig(capacity_mah=CAPACITY_MAH)
    state = fly(5.0, config=config)
    drain = drain_frac_per_s(state, config)
    assert drain == pytest.approx(CURRENT_A / 3.6 / CAPACITY_MAH, rel=1e-6)
    assert 1.0 / drain == pytest.approx(424.3, abs=1.0)  # about 7 minutes, as the SITL's


def test_capacity_inferred_once_enough_of_the_pack_is_used() -> None:
    config = EnergyConfig()
    early = fly(20.0, config=config)  # 4.7 % used: not yet
    assert drain_frac_per_s(early, config) is None
    later = fly(60.0, config=config)  # 14 %
    assert later.capacity_mah == pytest.approx(CAPACITY_MAH, rel=0.08)
    drain = drain_frac_per_s(later, config)
    assert drain == pytest.approx(CURRENT_A / 3.6 / CAPACITY_MAH, rel=0.08)


def test_missing_nan_and_out_of_range_readings_are_skipped_a_spike_is_diluted() -> None:
    config = EnergyConfig(capacity_mah=CAPACITY_MAH)
    clean = fly(30.0, config=config)
    noisy = fly(30.0, config=config,
                noise={10: None, 11: math.nan, 12: -5.0, 13: 1e6, 40: 200.0})
    assert noisy.current_a is not None and clean.current_a is not None
    assert noisy.current_a == pytest.approx(clean.current_a, rel=0.05)


def test_current_changes_are_followed_with_the_smoothing_time_constant() -> None:
    config = EnergyConfig(capacity_mah=CAPACITY_MAH, smoothing_s=10.0)
    state = fly(30.0, config=config, current_a=20.0)
    state = fly(10.0, config=config, state=state, t0_s=30.5, consumed0_mah=170.0, current_a=30.0)
    assert state.current_a is not None
    assert state.current_a == pytest.approx(20.0 + 10.0 * (1.0 - math.exp(-1.0)), abs=0.3)


def test_a_fresh_pack_starts_a_new_span_and_keeps_the_capacity_learnt() -> None:
    config = EnergyConfig()
    state = fly(120.0, config=config)  # 28 % used
    learnt = state.capacity_mah
    assert learnt == pytest.approx(CAPACITY_MAH, rel=0.05)
    swapped = update(state, BatteryReading(200.0, 1.0, 0.0, 0.0), config)  # BATTERY_RESET 100 %
    assert swapped.span_start_remaining_frac == 1.0 and swapped.span_start_consumed_mah == 0.0
    assert swapped.capacity_mah == learnt
    assert drain_frac_per_s(swapped, config) is not None


def test_an_old_reading_changes_nothing() -> None:
    config = EnergyConfig(capacity_mah=CAPACITY_MAH)
    state = fly(10.0, config=config)
    assert update(state, BatteryReading(1.0, 0.1, 100.0, 5.0), config) == state


def test_need_home_is_the_reserve_plus_the_drain_over_the_way_home_with_margin() -> None:
    leg = HomeLeg(return_speed_m_s=5.0, land_speed_m_s=0.5, margin_frac=0.25, reserve_frac=0.2)
    # 100 m at 5 m/s, 10 m down at 1.5 m/s, the last 10 m at 0.5 m/s
    flight_s = 20.0 + 10.0 / 1.5 + 20.0
    assert home_time_s(100.0, 20.0, leg) == pytest.approx(flight_s * 1.25)
    assert home_time_s(100.0, 4.0, leg) == pytest.approx((20.0 + 8.0) * 1.25)
    drain = CURRENT_A / 3.6 / CAPACITY_MAH
    assert home_need_frac(drain, 100.0, 20.0, leg) == pytest.approx(
        0.2 + drain * flight_s * 1.25)
    assert home_need_frac(drain, 0.0, 0.0, leg) == pytest.approx(0.2)


def test_bad_configuration_is_refused() -> None:
    with pytest.raises(ValueError, match="capacity_mah"):
        EnergyConfig(capacity_mah=0.0)
    with pytest.raises(ValueError, match="smoothing_s"):
        EnergyConfig(smoothing_s=math.nan)
