"""Setpoint clamping, NaN rejection, ENU -> NED packing and the streamer's stale cut-off."""

from __future__ import annotations

import asyncio
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.motion import VelocityEnu, VelocityEnvelope
from companion.vehicle.setpoints import (
    NEUTRAL,
    SetpointStreamer,
    pack_setpoint,
    sanitize,
)
from swarmcore.clock import ManualClock
from swarmcore.mavlink import MAVLinkMessage, encoder

LIMITS = VelocityEnvelope(max_horizontal_m_s=5.0, max_up_m_s=2.0, max_down_m_s=1.0,
                        max_yaw_rate_rad_s=1.0)


def test_inside_limits_passes_unchanged() -> None:
    cmd = VelocityEnu(1.0, -2.0, 0.5, 0.3)
    out = sanitize(cmd, LIMITS)
    assert out.command == cmd and not out.clamped and not out.rejected


def test_horizontal_speed_is_scaled_keeping_direction() -> None:
    out = sanitize(VelocityEnu(30.0, 40.0, 0.0, 0.0), LIMITS)
    assert out.clamped
    assert math.hypot(out.command.vx_m_s, out.command.vy_m_s) == pytest.approx(5.0)
    assert out.command.vx_m_s / out.command.vy_m_s == pytest.approx(0.75)


def test_vertical_and_yaw_rate_limits() -> None:
    up = sanitize(VelocityEnu(0.0, 0.0, 9.0, 5.0), LIMITS).command
    down = sanitize(VelocityEnu(0.0, 0.0, -9.0, -5.0), LIMITS).command
    assert (up.vz_m_s, up.omega_rad_s) == (2.0, 1.0)
    assert (down.vz_m_s, down.omega_rad_s) == (-1.0, -1.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_is_rejected_and_replaced_by_zero_velocity(bad: float) -> None:
    for i in range(4):
        values = [0.5, 0.5, 0.5, 0.1]
        values[i] = bad
        out = sanitize(VelocityEnu(*values), LIMITS)
        assert out.rejected and out.command == NEUTRAL


def test_pack_converts_enu_to_ned_velocity_and_yaw_rate() -> None:
    # ENU: 1 m/s east, 2 m/s north, 0.5 m/s up, 0.2 rad/s counter-clockwise.
    msg = pack_setpoint(VelocityEnu(1.0, 2.0, 0.5, 0.2), 3, 1, 12345)
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (msg.coordinate_frame, msg.type_mask) == (1, 1479)
    assert (msg.vx, msg.vy, msg.vz, msg.yaw_rate) == (2.0, 1.0, -0.5, -0.2)
    assert (msg.target_system, msg.target_component, msg.time_boot_ms) == (3, 1, 12345)
    msg.pack(encoder(1, 191))  # it packs as a valid MAVLink 2 frame


def test_pack_refuses_non_finite() -> None:
    with pytest.raises(ValueError):
        pack_setpoint(VelocityEnu(math.nan, 0.0, 0.0, 0.0), 1, 1, 0)


@given(st.tuples(*[st.floats(allow_nan=True, allow_infinity=True, width=64)] * 4))
def test_whatever_the_controller_says_the_wire_gets_finite_values_inside_limits(
    values: tuple[float, float, float, float],
) -> None:
    out = sanitize(VelocityEnu(*values), LIMITS).command
    msg = pack_setpoint(out, 1, 1, 0)
    fields = (msg.vx, msg.vy, msg.vz, msg.yaw_rate)
    assert all(math.isfinite(v) for v in fields)
    assert math.hypot(msg.vx, msg.vy) <= LIMITS.max_horizontal_m_s * (1 + 1e-9)
    assert -LIMITS.max_up_m_s <= msg.vz <= LIMITS.max_down_m_s  # NED: down is positive
    assert abs(msg.yaw_rate) <= LIMITS.max_yaw_rate_rad_s


def make_streamer(clock: ManualClock) -> tuple[SetpointStreamer, list[MAVLinkMessage]]:
    sent: list[MAVLinkMessage] = []
    streamer = SetpointStreamer(sent.append, clock, LIMITS, 1, 1, rate_hz=20.0,
                                stale_after_s=0.25)
    return streamer, sent


def test_streams_the_fresh_command_and_stops_when_it_goes_stale() -> None:
    clock = ManualClock(100.0)
    streamer, sent = make_streamer(clock)
    assert not streamer.tick()  # nothing submitted: nothing sent
    streamer.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
    for _ in range(5):  # 0.2 s without a new command: still fresh
        assert streamer.tick()
        clock.advance(0.05)
    assert len(sent) == 5 and all(m.vy == 1.0 for m in sent)  # 1 m/s east = NED vy
    clock.advance(0.06)  # 0.31 s since the submit: stale
    assert not streamer.tick()
    assert not streamer.streaming
    assert streamer.stats.stale_stops == 1
    for _ in range(40):  # and it stays silent: no free-running re-sender
        clock.advance(0.05)
        assert not streamer.tick()
    assert len(sent) == 5
    streamer.submit(VelocityEnu(0.0, 1.0, 0.0, 0.0))  # the controller is back
    assert streamer.tick() and sent[-1].vx == 1.0


def test_neutral_stream_is_bounded_and_ends_when_the_controller_takes_over() -> None:
    clock = ManualClock()
    streamer, sent = make_streamer(clock)
    streamer.neutral_for(1.0)
    for _ in range(10):
        assert streamer.tick()
        clock.advance(0.05)
    assert all((m.vx, m.vy, m.vz, m.yaw_rate) == (0.0, 0.0, 0.0, 0.0) for m in sent)
    assert streamer.stats.sent_neutral == 10
    streamer.submit(VelocityEnu(0.0, 0.0, 1.0, 0.0))
    assert streamer.tick() and sent[-1].vz == -1.0
    clock.advance(0.3)  # stale: and the neutral window does NOT come back to cover for it
    assert not streamer.tick()

    streamer.neutral_for(0.2)
    clock.advance(0.25)
    assert not streamer.tick()  # the neutral window closed by itself


def test_stop_silences_at_once() -> None:
    clock = ManualClock()
    streamer, sent = make_streamer(clock)
    streamer.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
    streamer.stop()
    assert not streamer.tick() and sent == []


def test_nan_from_the_controller_never_reaches_the_wire() -> None:
    clock = ManualClock()
    streamer, sent = make_streamer(clock)
    out = streamer.submit(VelocityEnu(math.nan, 1.0, 0.0, 0.0))
    assert out == NEUTRAL
    assert streamer.tick()
    assert (sent[0].vx, sent[0].vy, sent[0].vz, sent[0].yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    assert streamer.stats.rejected_non_finite == 1


async def test_run_sends_at_the_set_rate_of_the_injected_clock() -> None:
    clock = ManualClock()
    streamer, sent = make_streamer(clock)
    streamer.neutral_for(1.0)
    task = asyncio.get_running_loop().create_task(streamer.run())
    for _ in range(200):
        await asyncio.sleep(0)
        if clock.now_s() >= 2.0:
            break
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    # 1 s of neutral at 20 Hz: 20 sends (+1 at the boundary), then silence.
    assert 20 <= len(sent) <= 21
    assert clock.now_s() >= 1.0


def test_limits_must_be_positive() -> None:
    with pytest.raises(ValueError):
        VelocityEnvelope(max_horizontal_m_s=0.0)
    with pytest.raises(ValueError):
        VelocityEnvelope(max_yaw_rate_rad_s=math.nan)


def test_the_longest_recent_gap_is_remembered_for_a_few_seconds() -> None:
    """A failsafe mode reaches the heartbeat a second after the stall that caused it: by then
    the stream may have resumed, and the gap must still be known."""
    clock = ManualClock(0.0)
    streamer = SetpointStreamer(lambda msg: None, clock, LIMITS, 1, stale_after_s=0.25)
    assert streamer.longest_gap_s(0.0) == math.inf
    for _ in range(10):
        streamer.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
        assert streamer.tick()
        clock.advance(0.05)
    clock.advance(1.2)  # the tick stalled
    streamer.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
    assert streamer.tick()
    assert streamer.longest_gap_s(clock.now_s()) == pytest.approx(1.25)
    clock.advance(1.0)
    assert streamer.longest_gap_s(clock.now_s()) == pytest.approx(1.25)  # still remembered
    clock.advance(3.0)
    assert streamer.longest_gap_s(clock.now_s()) == pytest.approx(4.0)  # now: nothing sent
    streamer.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
    streamer.tick()
    clock.advance(3.1)
    streamer.submit(VelocityEnu(1.0, 0.0, 0.0, 0.0))
    streamer.tick()
    assert streamer.longest_gap_s(clock.now_s()) == pytest.approx(3.1)
