"""The JSON-lines logs, typed: what the companion writes (its flight log), what the stub vehicle
writes (its truth log) and what `groundstation report` reads. One module writes and reads them.

One record per line, a JSON object with its `kind`:
- `start` (`StartRecord`): sysid, mission_id, origin, plan digest, the configuration;
- `tick` (`TickRecord`): one control tick: vehicle-clock time, phase, pose and velocity (mission
  ENU), the command sent, tasks, neighbours, camera, detections, battery, compute time;
- `event` (`EventRecord`): t_s, what (phase_change, alert_out, vehicle, control_lost, ...),
  detail, and for some events previous / reason / takeover;
- `end` (`EndRecord`): t_s, reason, counters;
- `truth` (`TruthRecord`, the stub's truth log): the vehicle's true state (docs/stub.md).

Every record carries `wall_s` (Unix time at the write): logs of several drones and vehicles,
each on its own clock, are aligned on it. Fields a record does not know (written by a newer
writer, or passed to the untyped `FlightLog.write`) travel in `extra`: written as top-level
keys, read back into `extra`, never lost. Non-finite floats are written as null.

`JsonlLog` writes records through `swarmcore.logwriter.LogWriter` (a bounded queue and a writer
thread: never blocks the caller; a full queue drops and counts). `read_records` reads a log back
(a torn last line, from a kill, is skipped).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from swarmcore.logwriter import LogWriter, Opener, open_file

Vector = list[float]


def _now_s() -> float:
    return time.time()


@dataclass(frozen=True, slots=True, kw_only=True)
class StartRecord:
    """The companion's first record."""

    KIND: ClassVar[str] = "start"
    sysid: int
    mission_id: str
    origin: dict[str, Any]  # the plan's geodetic origin (lat_deg, lon_deg, alt_m)
    digest: str  # this drone's plan digest
    config: dict[str, Any]  # the companion's configuration, as JSON
    wall_s: float = field(default_factory=_now_s)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class TickRecord:
    """One control tick of the companion (docs/agent.md has every field)."""

    KIND: ClassVar[str] = "tick"
    t_s: float  # vehicle clock
    phase: str
    patrol_t_s: float | None = None
    pose: Vector | None = None  # [x_m, y_m, z_m, yaw_rad], mission ENU
    vel: Vector | None = None  # [vx_m_s, vy_m_s, vz_m_s]
    command: Vector | None = None  # [vx_m_s, vy_m_s, vz_m_s, omega_rad_s] as sent, or None
    mode: str | None = None  # the control mode of the objective
    tasks: list[list[Any]] | None = None  # [[name, error], ...] in priority order
    target: str | None = None
    neighbours: list[list[Any]] = field(default_factory=list)  # [[id, x, y, z, age_s], ...]
    camera: Vector | None = None  # [yaw_rad, pitch_rad]
    detections: list[Vector] | None = None  # [[x_m, y_m, confidence], ...]
    battery: float | None = None  # 0..1
    compute_ms: float | None = None
    wall_s: float = field(default_factory=_now_s)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class EventRecord:
    """Something that happened: a phase change, an alert sent or received, a vehicle request."""

    KIND: ClassVar[str] = "event"
    t_s: float | None
    what: str
    detail: Any = None
    previous: str | None = None  # phase_change: the phase left
    reason: str | None = None  # phase_change: why
    takeover: bool | None = None  # control_lost: a pilot's (or another system's) takeover
    wall_s: float = field(default_factory=_now_s)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class EndRecord:
    """The companion's last record."""

    KIND: ClassVar[str] = "end"
    t_s: float | None
    reason: str
    counters: dict[str, Any] = field(default_factory=dict)
    comms_drops: dict[str, Any] | None = None
    wall_s: float = field(default_factory=_now_s)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class TruthRecord:
    """The stub vehicle's true state (no GPS noise); units and frames in docs/stub.md."""

    KIND: ClassVar[str] = "truth"
    time_s: float  # simulated time since boot
    sysid: int
    autopilot: str
    lat_deg: float
    lon_deg: float
    alt_m: float
    north_m: float  # local NED about the vehicle's home
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    yaw_rad: float  # clockwise from north
    mode: str
    armed: bool
    landed: bool
    ready: bool
    battery_remaining: float  # 0..1
    battery_v: float
    fence_breached: bool
    commands_executed: int
    wall_s: float = field(default_factory=lambda: round(time.time(), 4))
    extra: dict[str, Any] = field(default_factory=dict)


LogRecord = StartRecord | TickRecord | EventRecord | EndRecord | TruthRecord
RECORD_TYPES: dict[str, type[LogRecord]] = {
    cls.KIND: cls for cls in (StartRecord, TickRecord, EventRecord, EndRecord, TruthRecord)
}
_FIELDS: dict[type[LogRecord], tuple[str, ...]] = {
    cls: tuple(f.name for f in dataclasses.fields(cls) if f.name != "extra")
    for cls in RECORD_TYPES.values()
}
_REQUIRED: dict[type[LogRecord], frozenset[str]] = {
    cls: frozenset(
        f.name
        for f in dataclasses.fields(cls)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    )
    for cls in RECORD_TYPES.values()
}
_OMIT_IF_NONE: dict[type[LogRecord], frozenset[str]] = {
    EventRecord: frozenset({"previous", "reason", "takeover"}),
}


def record_from_fields(kind: str, fields: dict[str, Any]) -> LogRecord:
    """The typed record of `kind` from keyword fields; unknown fields go into `extra`.
    ValueError for an unknown kind, TypeError for a missing field."""
    cls = RECORD_TYPES.get(kind)
    if cls is None:
        raise ValueError(f"unknown log record kind {kind!r} (known: {sorted(RECORD_TYPES)})")
    names = _FIELDS[cls]
    known = {k: v for k, v in fields.items() if k in names}
    extra = {k: v for k, v in fields.items() if k not in names and k != "kind"}
    return cls(**known, extra=extra)


def _clean(value: Any) -> Any:
    """JSON-safe: non-finite floats become null, tuples become lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def to_json(record: LogRecord) -> dict[str, Any]:
    """The record as the JSON object of its line (`kind` first, `extra` flattened)."""
    cls = type(record)
    omit = _OMIT_IF_NONE.get(cls, frozenset())
    obj: dict[str, Any] = {"kind": cls.KIND}
    for name in _FIELDS[cls]:
        value = getattr(record, name)
        if value is None and name in omit:
            continue
        obj[name] = value
    for key, value in record.extra.items():
        obj.setdefault(key, value)
    return obj


def encode(record: LogRecord) -> bytes:
    """One line of JSON, newline-terminated."""
    text = json.dumps(_clean(to_json(record)), separators=(",", ":"))
    return (text + "\n").encode("utf-8")


def from_json(obj: dict[str, Any], default_kind: str | None = None) -> LogRecord | None:
    """The typed record of a line's object; None if its kind is unknown or a field is missing.
    `default_kind` stands for a missing `kind` (truth logs written before it was added)."""
    cls = RECORD_TYPES.get(str(obj.get("kind", default_kind)))
    if cls is None:
        return None
    names = _FIELDS[cls]
    if not _REQUIRED[cls] <= obj.keys():
        return None
    known = {k: v for k, v in obj.items() if k in names}
    extra = {k: v for k, v in obj.items() if k not in names and k != "kind"}
    try:
        return cls(**known, extra=extra)
    except TypeError:
        return None


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """Every complete JSON object of a JSON-lines file ([] if there is none; a torn last line,
    from a kill, and lines that are not objects are skipped)."""
    objects: list[dict[str, Any]] = []
    if not path.exists():
        return objects
    with path.open(encoding="utf-8", errors="replace") as f:
        for line in f:
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(obj, dict):
                objects.append(obj)
    return objects


def read_records(path: Path, default_kind: str | None = None) -> list[LogRecord]:
    """Every record of a log, typed, in file order (unknown kinds and torn lines skipped)."""
    records = []
    for obj in read_jsonl(path):
        record = from_json(obj, default_kind)
        if record is not None:
            records.append(record)
    return records


class JsonlLog:
    """Appends typed records to a JSON-lines file from a writer thread (see `LogWriter`):
    `append` never blocks; when the queue is full the record is dropped and counted."""

    def __init__(
        self,
        path: Path,
        *,
        truncate: bool = False,
        queue_size: int = 4096,
        flush_period_s: float = 1.0,
        opener: Opener = open_file,
    ) -> None:
        self.path = path
        self._writer = LogWriter(
            path,
            truncate=truncate,
            queue_size=queue_size,
            flush_period_s=flush_period_s,
            opener=opener,
        )

    @property
    def records(self) -> int:
        """Records accepted for writing."""
        return self._writer.counters.queued

    @property
    def dropped(self) -> int:
        """Records dropped (queue full, or appended after close)."""
        return self._writer.counters.dropped

    @property
    def writer(self) -> LogWriter:
        return self._writer

    def append(self, record: LogRecord) -> bool:
        """Queue one record; False if it was dropped."""
        return self._writer.put(encode(record))

    def close(self) -> None:
        """Write what is queued, flush and close (idempotent)."""
        self._writer.close()
