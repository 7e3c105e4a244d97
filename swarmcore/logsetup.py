"""Logging set-up for the command-line programs (libraries only call logging.getLogger)."""

from __future__ import annotations

import logging
import sys

_FORMAT = "%(asctime)s %(levelname)-7s %(drone)s%(name)s: %(message)s"


class _DroneFilter(logging.Filter):
    """Puts the drone id (or nothing) into every record as `drone`."""

    def __init__(self, drone_label: str) -> None:
        super().__init__()
        self.drone_label = drone_label

    def filter(self, record: logging.LogRecord) -> bool:
        if not hasattr(record, "drone"):
            record.drone = self.drone_label
        return True


def configure_logging(level: str = "INFO", drone_id: int | None = None) -> None:
    """Log to stderr at `level`; records carry `[drone N]` when a drone id is given."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(_FORMAT))
    handler.addFilter(_DroneFilter(f"[drone {drone_id}] " if drone_id is not None else ""))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())


class RateLimitedLog:
    """Logs a recurring problem at most once per `period_s` of wall time, with a count.

    For bad input on a link: every bad frame is counted, but the log is not flooded.
    """

    def __init__(self, logger: logging.Logger, period_s: float = 5.0) -> None:
        self._logger = logger
        self._period_s = period_s
        self._last_s: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warning(self, key: str, now_s: float, msg: str, *args: object) -> None:
        last = self._last_s.get(key)
        if last is not None and now_s - last < self._period_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        suppressed = self._suppressed.pop(key, 0)
        self._last_s[key] = now_s
        suffix = f" ({suppressed} more since last report)" if suppressed else ""
        self._logger.warning(msg + suffix, *args)
