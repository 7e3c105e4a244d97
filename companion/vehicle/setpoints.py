"""The setpoint streamer: the only sender of SET_POSITION_TARGET_LOCAL_NED in the project.

The controller's command u = [vx, vy, vz, omega] (`companion.motion.VelocityEnu`, mission ENU
frame) is checked (finite, else replaced by a zero-velocity command and counted), clamped to the
vehicle's `VelocityEnvelope` only as the last guard (the controller has saturated it against the
same envelope with its priorities, so a command inside is never altered), turned into NED with
`swarmcore.frames.command_enu_to_ned` and packed as a velocity + yaw-rate target
(MAV_FRAME_LOCAL_NED, type_mask 1479), valid on PX4 OFFBOARD and ArduPilot GUIDED.

Streaming follows the autopilot rules (DESIGN.md):

- it sends at a fixed rate (default 20 Hz of the injected clock: the vehicle's clock follows a
  stub speed-up), but only the controller's latest command, and only while that command is fresh;
- when the controller stops feeding it for `stale_after_s`, it STOPS sending: there is no
  free-running re-sender, so a hung agent trips the autopilot's own failsafe (PX4 COM_OF_LOSS_T,
  ArduPilot GUID_TIMEOUT) instead of flying on the last command;
- `neutral_for(duration_s)` streams a zero-velocity setpoint for a bounded time, before asking
  for OFFBOARD / GUIDED (PX4 needs > 2 Hz for about a second first), until the controller's first
  command arrives or the window closes.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from companion.motion import ZERO_VELOCITY, VelocityEnu, VelocityEnvelope
from swarmcore.clock import Clock
from swarmcore.frames import command_enu_to_ned
from swarmcore.logsetup import RateLimitedLog
from swarmcore.mavlink.codec import MAVLinkMessage, mavlink2

logger = logging.getLogger(__name__)

MAV_FRAME_LOCAL_NED = 1
# Ignore position (1|2|4), acceleration (64|128|256) and yaw (1024): velocity + yaw rate.
TYPE_MASK_VELOCITY_YAW_RATE = 1479


NEUTRAL = ZERO_VELOCITY
GAP_NOTED_S = 0.2  # a pause in the stream longer than this is remembered ...
GAP_WINDOW_S = 3.0  # ... for this long (vehicle seconds)


@dataclass(frozen=True, slots=True)
class Sanitized:
    """A command made safe to send: `rejected` if it was not finite (then it is NEUTRAL),
    `clamped` if it lay outside the envelope and was cut to it."""

    command: VelocityEnu
    rejected: bool = False
    clamped: bool = False


def _as_float(value: object) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def sanitize(command: VelocityEnu, envelope: VelocityEnvelope) -> Sanitized:
    """The command checked finite and clamped inside `envelope`; a command inside the envelope is
    returned as it is."""
    values = VelocityEnu(*(_as_float(v) for v in (command.vx_m_s, command.vy_m_s,
                                                   command.vz_m_s, command.omega_rad_s)))
    if not values.is_finite():
        return Sanitized(NEUTRAL, rejected=True)
    if envelope.contains(values):
        return Sanitized(values)
    return Sanitized(envelope.clamp(values), clamped=True)


def pack_setpoint(
    command: VelocityEnu, target_system: int, target_component: int, time_boot_ms: int
) -> MAVLinkMessage:
    """SET_POSITION_TARGET_LOCAL_NED for an already sanitized ENU command."""
    if not command.is_finite():
        raise ValueError(f"refusing to pack a non-finite setpoint {command}")
    vn, ve, vd, yaw_rate_ned = command_enu_to_ned(
        command.vx_m_s, command.vy_m_s, command.vz_m_s, command.omega_rad_s
    )
    return mavlink2.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF, target_system, target_component, MAV_FRAME_LOCAL_NED,
        TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, 0.0, yaw_rate_ned,
    )


@dataclass(slots=True)
class StreamerStats:
    """Counters for logs and tests."""

    sent: int = 0
    sent_neutral: int = 0
    submitted: int = 0
    rejected_non_finite: int = 0
    clamped: int = 0
    stale_stops: int = 0
    last_sent_s: float | None = None


class SetpointStreamer:
    """Streams the controller's commands to one vehicle at a fixed rate while they are fresh."""

    def __init__(
        self,
        send: Callable[[MAVLinkMessage], None],
        clock: Clock,
        envelope: VelocityEnvelope,
        target_system: int,
        target_component: int = 1,
        *,
        rate_hz: float = 20.0,
        stale_after_s: float = 0.25,
        time_boot_ms: Callable[[], int] | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        if not (math.isfinite(stale_after_s) and stale_after_s > 0.0):
            raise ValueError(f"stale_after_s must be positive, got {stale_after_s}")
        self._send = send
        self._clock = clock
        self.envelope = envelope
        self.target_system = target_system
        self.target_component = target_component
        self.period_s = 1.0 / rate_hz
        self.stale_after_s = stale_after_s
        self._time_boot_ms = time_boot_ms or (lambda: int(clock.now_s() * 1000.0))
        self._command: VelocityEnu | None = None
        self._command_s = -math.inf
        self._neutral_until_s = -math.inf
        self._was_streaming = False
        self._gaps: deque[tuple[float, float]] = deque(maxlen=64)  # (ended at, length) in s
        self.stats = StreamerStats()
        self._bad_log = RateLimitedLog(logger)

    # -- fed by the control tick -------------------------------------------------------------
    def submit(self, command: VelocityEnu) -> VelocityEnu:
        """The controller's latest command; returns what will actually be sent."""
        now_s = self._clock.now_s()
        result = sanitize(command, self.envelope)
        self.stats.submitted += 1
        if result.rejected:
            self.stats.rejected_non_finite += 1
            self._bad_log.warning("nonfinite", now_s,
                                  "non-finite command %s: sending zero velocity", command)
        elif result.clamped:
            self.stats.clamped += 1
        self._command = result.command
        self._command_s = now_s
        self._neutral_until_s = -math.inf  # the controller has taken over
        return result.command

    def neutral_for(self, duration_s: float) -> None:
        """Stream zero velocity for `duration_s` from now (or until the controller submits)."""
        now_s = self._clock.now_s()
        self._neutral_until_s = max(self._neutral_until_s, now_s + max(0.0, duration_s))
        self._command = None
        self._command_s = -math.inf

    def stop(self) -> None:
        """Stop streaming now (hold, RTL, land, disarm): forget the command and neutral window."""
        self._command = None
        self._command_s = -math.inf
        self._neutral_until_s = -math.inf
        self._was_streaming = False

    # -- the decision, a pure function of the clock -------------------------------------------
    def due(self, now_s: float) -> VelocityEnu | None:
        """What to send at `now_s`: the fresh command, NEUTRAL inside a neutral window, or None."""
        if self._command is not None and now_s - self._command_s <= self.stale_after_s:
            return self._command
        if now_s < self._neutral_until_s:
            return NEUTRAL
        return None

    @property
    def streaming(self) -> bool:
        return self.due(self._clock.now_s()) is not None

    def tick(self) -> bool:
        """Send one setpoint if one is due; True if sent."""
        now_s = self._clock.now_s()
        command = self.due(now_s)
        if command is None:
            if self._was_streaming:
                self._was_streaming = False
                self.stats.stale_stops += 1
                logger.warning("controller output stale for %.2f s: setpoint stream stopped "
                               "(the autopilot's failsafe takes over)", self.stale_after_s)
            return False
        self._was_streaming = True
        msg = pack_setpoint(command, self.target_system, self.target_component,
                            self._time_boot_ms())
        self._send(msg)
        self.stats.sent += 1
        if command is NEUTRAL and self._command is None:
            self.stats.sent_neutral += 1
        last_s = self.stats.last_sent_s
        if last_s is not None and now_s - last_s > GAP_NOTED_S:
            self._gaps.append((now_s, now_s - last_s))
        self.stats.last_sent_s = now_s
        return True

    def longest_gap_s(self, now_s: float, window_s: float = GAP_WINDOW_S) -> float:
        """The longest time without a setpoint going out, among the gaps that ended in the last
        `window_s` and the one going on now (inf before the first setpoint). An autopilot's
        failsafe reaches the heartbeat a second or so after the gap that caused it."""
        last_s = self.stats.last_sent_s
        if last_s is None:
            return math.inf
        while self._gaps and now_s - self._gaps[0][0] > window_s:
            self._gaps.popleft()
        return max([now_s - last_s, *(length_s for _, length_s in self._gaps)])

    async def run(self) -> None:
        """Tick at the fixed rate until cancelled."""
        next_s = self._clock.now_s()
        while True:
            self.tick()
            next_s += self.period_s
            now_s = self._clock.now_s()
            if next_s < now_s - self.period_s:  # fell behind: do not burst to catch up
                next_s = now_s
            await self._clock.sleep(max(0.0, next_s - now_s))
