"""Link health from the vehicle's heartbeats: connected, lost, and back again.

MAVLink heartbeats are sent at 1 Hz; a link counts as lost after about 4-5 missed heartbeats.
Heartbeat periods are in the vehicle's time (a stub run K times faster sends K heartbeats per wall
second), so the silence is measured in vehicle seconds (`lost_after_s`, default 4.5) AND must also
last at least `min_wall_gap_s` of wall time (default 1.5 s), so that a sped-up run on a busy machine
does not call a short scheduling hiccup a lost link. A pure object: the adapter feeds heartbeat
arrivals and polls `update`.
"""

from __future__ import annotations

import enum
import logging
import math

logger = logging.getLogger(__name__)


class LinkState(enum.Enum):
    WAITING = "waiting"  # no heartbeat yet
    CONNECTED = "connected"
    LOST = "lost"


class LinkWatch:
    """Tracks the vehicle's heartbeats; `update` returns the state and logs each change."""

    def __init__(self, lost_after_s: float = 4.5, min_wall_gap_s: float = 1.5) -> None:
        if not (math.isfinite(lost_after_s) and lost_after_s > 0.0):
            raise ValueError(f"lost_after_s must be positive, got {lost_after_s}")
        if not (math.isfinite(min_wall_gap_s) and min_wall_gap_s >= 0.0):
            raise ValueError(f"min_wall_gap_s must be >= 0, got {min_wall_gap_s}")
        self.lost_after_s = lost_after_s
        self.min_wall_gap_s = min_wall_gap_s
        self.state = LinkState.WAITING
        self.last_heartbeat_s = -math.inf
        self.last_heartbeat_wall_s = -math.inf
        self.losses = 0
        self.reconnections = 0

    def heartbeat(self, now_s: float, wall_s: float) -> LinkState:
        """A heartbeat from the vehicle arrived at vehicle time `now_s`, wall time `wall_s`."""
        self.last_heartbeat_s = now_s
        self.last_heartbeat_wall_s = wall_s
        if self.state is LinkState.LOST:
            self.reconnections += 1
            logger.warning("vehicle link back (after loss #%d)", self.losses)
        elif self.state is LinkState.WAITING:
            logger.info("vehicle link up (first heartbeat)")
        self.state = LinkState.CONNECTED
        return self.state

    def update(self, now_s: float, wall_s: float) -> LinkState:
        """The state now: LOST once the vehicle has been silent long enough on both clocks."""
        if (
            self.state is LinkState.CONNECTED
            and now_s - self.last_heartbeat_s > self.lost_after_s
            and wall_s - self.last_heartbeat_wall_s > self.min_wall_gap_s
        ):
            self.state = LinkState.LOST
            self.losses += 1
            logger.warning("vehicle link lost: no heartbeat for %.1f s (vehicle time)",
                           now_s - self.last_heartbeat_s)
        return self.state

    @property
    def connected(self) -> bool:
        return self.state is LinkState.CONNECTED
