"""The patrol's progress on disk, so that a battery swap (or a crash) loses nothing.

    STATE_DIR/progress_drone<N>.json
    {"version": 1, "mission_id": "paper", "digest": "<drone_digest of the plan part flown>",
     "drone_id": 1, "status": "await_swap", "tau_s": 212.4, "end_s": 540.0, "wall_s": ...}

`status` is `flying` (written while the patrol runs, every `PROGRESS_EVERY_S` of tau),
`await_swap` (landed home on energy: waiting for a fresh battery and the operator's RESUME) or
`finished` (the patrol reached its end). A companion started with a file for the same plan part
(digest) and drone that is not `finished` starts in the waiting state at that tau; a file for
another plan is left alone until this mission writes its own progress over it.

The file is written atomically (a temp file beside it, flushed and synced, then `os.replace`):
a companion computer powered from the swapped pack loses at worst the last few seconds of tau.
Only the file this module writes is ever replaced; nothing is deleted.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from enum import StrEnum
from pathlib import Path

from swarmcore.errors import ConfigError

PROGRESS_VERSION = 1
PROGRESS_EVERY_S = 5.0  # of patrol time between two writes while flying


class ProgressStatus(StrEnum):
    FLYING = "flying"
    AWAIT_SWAP = "await_swap"
    FINISHED = "finished"


@dataclass(frozen=True, slots=True)
class Progress:
    mission_id: str
    digest: str
    drone_id: int
    status: ProgressStatus
    tau_s: float
    end_s: float
    wall_s: float = 0.0

    def same_flight(self, other: Progress) -> bool:
        return (self.mission_id, self.digest, self.drone_id) == (
            other.mission_id, other.digest, other.drone_id
        )

    def worth_writing(self, last: Progress | None) -> bool:
        """A new status, or tau moved on by PROGRESS_EVERY_S since `last` was written."""
        if last is None or not self.same_flight(last) or self.status is not last.status:
            return True
        return abs(self.tau_s - last.tau_s) >= PROGRESS_EVERY_S


def progress_path(state_dir: Path, drone_id: int) -> Path:
    return state_dir / f"progress_drone{drone_id}.json"


def to_json(progress: Progress) -> str:
    data = {"version": PROGRESS_VERSION, **asdict(progress)}
    data["status"] = progress.status.value
    return json.dumps(data, sort_keys=True) + "\n"


def from_json(text: str, where: str) -> Progress:
    """The progress in `text`; ConfigError (one line, naming `where`) when it is not one."""
    try:
        data = json.loads(text)
        if not isinstance(data, dict) or data.get("version") != PROGRESS_VERSION:
            raise ValueError(f"not a version {PROGRESS_VERSION} progress record")
        progress = Progress(
            mission_id=str(data["mission_id"]),
            digest=str(data["digest"]),
            drone_id=int(data["drone_id"]),
            status=ProgressStatus(data["status"]),
            tau_s=float(data["tau_s"]),
            end_s=float(data["end_s"]),
            wall_s=float(data.get("wall_s", 0.0)),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"progress file {where} unreadable ({exc}); move it away to start "
                          "the mission afresh") from None
    if not (math.isfinite(progress.tau_s) and math.isfinite(progress.end_s)):
        raise ConfigError(f"progress file {where}: non-finite tau")
    return progress


def read_progress(path: Path) -> Progress | None:
    """The progress kept at `path`, None when there is none."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"cannot read progress file {path}: {exc}") from None
    return from_json(text, str(path))


def write_progress(path: Path, progress: Progress) -> None:
    """Replace `path` with `progress`, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as tmp:
            tmp.write(to_json(progress))
            tmp.flush()
            os.fsync(tmp.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)  # our own temp file only
        raise
