"""Who flies the vehicle (companion.ownership): never fight a pilot, retake only our own stall's
failsafe hold, bounded, read the mode after a link outage, give the vehicle back on resume."""

from __future__ import annotations

import itertools
import math

import pytest

from companion.ownership import (
    OwnershipConfig,
    OwnershipInputs,
    OwnershipState,
    released,
    step,
    took_control,
)
from companion.vehicle.autopilot import ArduCopter, FlightMode, Px4
from swarmcore.wire import ControlHolder

CONFIG = OwnershipConfig(max_retakes=3, retake_window_s=60.0, retake_spacing_s=3.0)
M = FlightMode
PX4_HOLD_GAP_S = Px4.stall_hold_gap_s


def tick(
    state: OwnershipState,
    t_s: float,
    mode: FlightMode,
    *,
    gap_s: float = 0.05,
    link_ok: bool = True,
    airborne: bool = True,
    wants: bool = True,
    resume: bool = False,
    hold_gap_s: float | None = PX4_HOLD_GAP_S,
) -> tuple[OwnershipState, bool, ControlHolder]:
    """One tick against PX4 unless `hold_gap_s` says otherwise."""
    state, out = step(
        state,
        OwnershipInputs(t_s, link_ok, mode, airborne, gap_s, wants,
                        stall_hold_gap_s=hold_gap_s, resume=resume),
        CONFIG,
    )
    return state, out.request_take_control, out.holder


def flying() -> OwnershipState:
    """Taken off and flying under our setpoints."""
    state, asked, _ = tick(OwnershipState(), 0.0, M.HOLD, airborne=False, gap_s=math.inf)
    assert asked
    state = took_control(state, ok=True)
    state, asked, holder = tick(state, 1.0, M.OFFBOARD)
    assert holder is ControlHolder.COMPANION and not asked
    return state


@pytest.mark.parametrize("mode", [M.HOLD, M.POSITION, M.RTL, M.LAND, M.MANUAL, M.MISSION])
def test_a_mode_change_we_did_not_ask_for_is_never_fought(mode: FlightMode) -> None:
    state = flying()
    state, asked, holder = tick(state, 2.0, mode, gap_s=0.05)  # we were streaming
    assert holder is ControlHolder.PILOT and not asked
    for t_s in range(3, 300, 3):
        state, asked, holder = tick(state, float(t_s), mode)
        assert not asked and holder is ControlHolder.PILOT


def test_our_own_stall_is_retaken_bounded_and_spaced() -> None:
    state = flying()
    state, asked, holder = tick(state, 10.0, M.HOLD, gap_s=1.2)  # we had stopped streaming
    assert holder is ControlHolder.FAILSAFE and asked
    state = took_control(state, ok=False)
    requests = [10.0]
    t_s = 10.0
    while t_s < 40.0:
        t_s += 0.05
        state, asked, _ = tick(state, t_s, M.HOLD, gap_s=5.0)
        if asked:
            requests.append(t_s)
            state = took_control(state, ok=False)
    assert len(requests) == CONFIG.max_retakes
    assert all(b - a >= CONFIG.retake_spacing_s - 1e-9 for a, b in itertools.pairwise(requests))


def test_a_hold_after_a_gap_too_short_for_px4s_failsafe_is_somebodys() -> None:
    """A 0.3 s gap is far under COM_OF_LOSS_T: PX4 did not hold because of it."""
    state = flying()
    state, asked, holder = tick(state, 10.0, M.HOLD, gap_s=0.3)
    assert holder is ControlHolder.PILOT and not asked


@pytest.mark.parametrize("outage", [False, True])
def test_on_ardupilot_a_hold_is_never_our_stall(outage: bool) -> None:
    """ArduCopter stops in GUIDED on GUID_TIMEOUT and never switches to LOITER for a stalled
    stream or a lost link: a LOITER after either is a pilot's or a ground station's."""
    state = flying()
    if outage:
        state, _, _ = tick(state, 5.0, M.OFFBOARD, link_ok=False, hold_gap_s=None)
    state, asked, holder = tick(state, 10.0, M.HOLD, gap_s=5.0, hold_gap_s=None)
    assert holder is ControlHolder.PILOT and not asked
    assert ArduCopter.stall_hold_gap_s is None


def test_a_retaken_failsafe_goes_back_to_the_companion() -> None:
    state = flying()
    state, asked, _ = tick(state, 10.0, M.HOLD, gap_s=1.2)
    assert asked
    state = took_control(state, ok=True)
    state, asked, holder = tick(state, 10.5, M.OFFBOARD)
    assert holder is ControlHolder.COMPANION and not asked


def test_after_the_failsafe_hold_another_mode_change_is_a_takeover() -> None:
    state = flying()
    state, _, _ = tick(state, 10.0, M.HOLD, gap_s=1.2)
    state = took_control(state, ok=False)
    state, asked, holder = tick(state, 11.0, M.RTL, gap_s=2.0)
    assert holder is ControlHolder.PILOT and not asked
    state, asked, _ = tick(state, 20.0, M.HOLD, gap_s=10.0)
    assert not asked


def test_after_a_link_outage_the_mode_is_read_first_rtl_stays_rtl() -> None:
    state = flying()
    for t_s in (5.0, 6.0, 7.0):
        state, asked, _ = tick(state, t_s, M.OFFBOARD, link_ok=False, gap_s=3.0)
        assert not asked
    state, asked, holder = tick(state, 8.0, M.RTL, gap_s=4.0)
    assert holder is ControlHolder.PILOT and not asked


def test_after_a_link_outage_a_hold_is_the_failsafe_and_is_retaken() -> None:
    state = flying()
    state, _, _ = tick(state, 5.0, M.OFFBOARD, link_ok=False)
    state, asked, holder = tick(state, 8.0, M.HOLD, gap_s=0.0)
    assert holder is ControlHolder.FAILSAFE and asked


def test_after_a_short_outage_still_offboard_the_companion_goes_on() -> None:
    state = flying()
    state, _, _ = tick(state, 5.0, M.OFFBOARD, link_ok=False)
    state, asked, holder = tick(state, 5.5, M.OFFBOARD, gap_s=0.5)
    assert holder is ControlHolder.COMPANION and not asked


def test_resume_takes_the_vehicle_back_from_a_pilot() -> None:
    state = flying()
    state, _, holder = tick(state, 2.0, M.POSITION)
    assert holder is ControlHolder.PILOT
    state, asked, _ = tick(state, 3.0, M.POSITION, resume=True)
    assert asked
    state = took_control(state, ok=True)
    state, asked, holder = tick(state, 4.0, M.OFFBOARD)
    assert holder is ControlHolder.COMPANION and not asked


def test_our_own_land_is_no_takeover() -> None:
    state = released(flying())
    state, asked, holder = tick(state, 2.0, M.LAND, wants=False)
    assert holder is ControlHolder.NONE and not asked


def test_a_failed_first_take_control_is_retried_bounded() -> None:
    state, asked, _ = tick(OwnershipState(), 0.0, M.HOLD, airborne=False, gap_s=math.inf)
    assert asked
    state = took_control(state, ok=False)
    asked_at = []
    for i in range(1, 400):
        state, asked, _ = tick(state, i * 0.1, M.HOLD, airborne=False, gap_s=math.inf)
        if asked:
            asked_at.append(i * 0.1)
            state = took_control(state, ok=False)
    assert 1 <= len(asked_at) <= CONFIG.max_retakes


def test_nothing_is_asked_while_the_link_is_down_or_nothing_is_wanted() -> None:
    _, asked, _ = tick(OwnershipState(), 0.0, M.HOLD, link_ok=False)
    assert not asked
    _, asked, _ = tick(OwnershipState(), 0.0, M.HOLD, wants=False)
    assert not asked
