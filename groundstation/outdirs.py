"""Output directories the ground station writes, and the rule that keeps users' files safe: a
non-empty directory is replaced only with `--force` and only if it carries this program's marker
(it made it); anything else (the repository, a home folder, a user's folder) is refused in one
line and nothing is deleted."""

from __future__ import annotations

from pathlib import Path

from swarmcore.errors import ConfigError

RUN_MARKER = ".sar-swarm-run"  # in every run directory `groundstation simulate` makes
PLAN_MARKER = ".sar-swarm-plan"  # in every plan directory `groundstation plan` makes


def may_replace(out: Path, marker: str, force: bool, maker: str) -> bool:
    """Whether `out` holds something to replace (True), or is new or empty (False); ConfigError
    when it may not be used: not a directory, a symbolic link, not made by `maker`, no force."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out} exists and is not a directory: refusing to use it")
    if not out.is_dir() or not any(out.iterdir()):
        return False
    if not (out / marker).is_file():
        raise ConfigError(
            f"{out} is not empty and is not a directory made by {maker}: refusing to use it "
            "(nothing deleted); give a new or empty directory"
        )
    if not force:
        raise ConfigError(f"{out} holds an earlier output of {maker} (use --force to replace it)")
    if out.is_symlink():
        raise ConfigError(f"{out} is a symbolic link: refusing to replace it")
    return True


def mark(directory: Path, marker: str, maker: str) -> None:
    (directory / marker).write_text(f"made by {maker}; its --force may replace this directory\n")
