"""The per-drone flight log: typed records (`swarmcore.logrecords`), one JSON object per line,
written off the event loop.

Record kinds: `start`, `tick`, `event`, `end` (`StartRecord`, `TickRecord`, `EventRecord`,
`EndRecord`; their fields are documented there and in docs/agent.md). Every record carries
`wall_s` (Unix time): logs of several drones and vehicles, each on its own clock, are aligned
on it.

`FlightLog.append(record)` (typed) and `FlightLog.write(kind, **fields)` (the same record from
keyword fields) only encode the line and queue it: a writer thread writes and flushes it (at
once when idle, at least every second when busy), so a slow SD card never stalls the control
tick. A full queue drops the record and counts it (`dropped`); a killed companion loses at most
the last second. `close()` writes what is queued.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarmcore.logrecords import (
    EndRecord,
    EventRecord,
    JsonlLog,
    LogRecord,
    StartRecord,
    TickRecord,
    read_records,
    record_from_fields,
)
from swarmcore.logwriter import Opener, open_file

__all__ = [
    "EndRecord",
    "EventRecord",
    "FlightLog",
    "StartRecord",
    "TickRecord",
    "read_flight_log",
]


class FlightLog(JsonlLog):
    """Appends flight-log records to `path` (its folder is created)."""

    def __init__(
        self,
        path: Path,
        *,
        queue_size: int = 4096,
        flush_period_s: float = 1.0,
        opener: Opener = open_file,
    ) -> None:
        super().__init__(path, queue_size=queue_size, flush_period_s=flush_period_s, opener=opener)

    def write(self, kind: str, **fields: Any) -> bool:
        """`append` of the `kind` record ("start", "tick", "event", "end") built from `fields`
        (fields the record does not know go into its `extra`)."""
        return self.append(record_from_fields(kind, fields))


def read_flight_log(path: Path) -> list[LogRecord]:
    """Every complete record of a flight log, typed, in order (a torn last line is skipped)."""
    return read_records(path)
