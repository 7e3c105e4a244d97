"""The per-drone flight log: one JSON object per line, flushed as written.

Record kinds (field `kind`):
- `tick`: t_s (vehicle clock), phase, patrol_t_s, pose [x, y, z, yaw] and velocity [vx, vy, vz]
  (mission ENU), command [vx, vy, vz, omega] as sent (or null when no setpoint of ours), mode
  (control mode), tasks (active tasks in priority order: name and error), neighbours
  [[id, x, y, z, age_s], ...], camera [yaw, pitch], detections [[x, y, confidence], ...],
  battery, compute_ms. docs/agent.md has the full list.
- `event`: t_s, what (phase, target, failsafe, vehicle, alert_out, alert_in), detail.
- `start`: sysid, mission_id, origin, plan digest, the configuration.
- `end`: t_s, reason, counters.

Every record also carries `wall_s` (Unix time): logs of several drones and vehicles, each on its
own clock, are aligned on it.

Each line is flushed to the OS as it is written, so a killed companion loses nothing written.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import IO, Any


def _clean(value: Any) -> Any:
    """JSON-safe: non-finite floats become null, tuples become lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


class FlightLog:
    """Appends records to `path` (its folder is created)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file: IO[str] | None = path.open("a", encoding="utf-8")
        self.records = 0

    def write(self, kind: str, **fields: Any) -> None:
        if self._file is None:
            return
        record = {"kind": kind, "wall_s": time.time(), **fields}
        self._file.write(json.dumps(_clean(record), separators=(",", ":")) + "\n")
        self._file.flush()
        self.records += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def read_flight_log(path: Path) -> list[dict[str, Any]]:
    """Every complete record of a flight log (a torn last line, from a kill, is skipped)."""
    records: list[dict[str, Any]] = []
    with path.open(encoding="utf-8") as f:
        for line in f:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(record, dict):
                records.append(record)
    return records
