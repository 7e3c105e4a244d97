"""The truth log: one JSON object per line, flushed line by line so a killed stub loses nothing.

The fields are those of `VehicleCore.truth` and are documented in docs/stub.md, plus `wall_s`
(Unix time of the write), on which logs of several vehicles and companions are aligned.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TextIO


class TruthLog:
    """Appends JSON lines to `path` (created or truncated), each line flushed when written."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: TextIO | None = path.open("w", encoding="utf-8", buffering=1)
        self.lines = 0

    def write(self, record: dict[str, object]) -> None:
        if self._file is None:
            return
        stamped = {**record, "wall_s": round(time.time(), 4)}
        self._file.write(json.dumps(stamped, separators=(",", ":")) + "\n")
        self._file.flush()
        self.lines += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def read_truth_log(path: Path) -> list[dict[str, object]]:
    """Every complete record of a truth log (a torn last line, from a kill, is skipped)."""
    records: list[dict[str, object]] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict):
            records.append(record)
    return records
