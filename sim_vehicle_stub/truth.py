"""The truth log: the vehicle's true state, one `swarmcore.logrecords.TruthRecord` per line.

The fields are those of `VehicleCore.truth` and are documented in docs/stub.md, plus `wall_s`
(Unix time of the write), on which logs of several vehicles and companions are aligned. Lines
are written by a writer thread (`swarmcore.logwriter`), flushed as soon as it is idle and at
least every second, so the stub's loop never waits on the disk.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarmcore.logrecords import JsonlLog, TruthRecord, read_jsonl, record_from_fields


class TruthLog(JsonlLog):
    """Writes truth records to `path` (created or truncated)."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, truncate=True)

    @property
    def lines(self) -> int:
        return self.records

    def write(self, record: dict[str, Any]) -> bool:
        """One record from `VehicleCore.truth`'s fields."""
        return self.append(record_from_fields(TruthRecord.KIND, record))


def read_truth_log(path: Path) -> list[dict[str, Any]]:
    """Every complete record of a truth log as its JSON object (a torn last line is skipped)."""
    return read_jsonl(path)
