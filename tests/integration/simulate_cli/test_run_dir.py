"""`groundstation simulate --out/--force` never deletes a directory it did not make, and
`scripts/mission.sh` takes its options in any order (issue 12). No mission is flown here."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation import cli
from groundstation.simulate import RUN_MARKER, prepare_run_dir
from swarmcore.errors import ConfigError

REPO = Path(__file__).resolve().parents[3]
SCRIPTS = REPO / "scripts"


def _user_folder(path: Path) -> dict[str, bytes]:
    """A non-empty folder of someone else's files; returns what it holds."""
    (path / "notes").mkdir(parents=True)
    (path / "thesis.tex").write_bytes(b"\\documentclass{article}\n")
    (path / "notes" / "todo.txt").write_bytes(b"back up\n")
    return _contents(path)


def _contents(path: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()
    }


# ---------------------------------------------------------------------- prepare_run_dir
@pytest.mark.parametrize("force", [False, True])
def test_a_non_empty_folder_it_did_not_make_is_refused_and_left_intact(
    tmp_path: Path, force: bool
) -> None:
    before = _user_folder(tmp_path / "mine")
    with pytest.raises(ConfigError, match="not a directory made by groundstation simulate"):
        prepare_run_dir(tmp_path / "mine", force)
    assert _contents(tmp_path / "mine") == before


def test_a_previous_run_is_replaced_with_force_only(tmp_path: Path) -> None:
    run = tmp_path / "run"
    prepare_run_dir(run, force=False)
    (run / "logs").mkdir()
    (run / "logs" / "drone1.jsonl").write_text("{}\n")
    with pytest.raises(ConfigError, match="use --force"):
        prepare_run_dir(run, force=False)
    assert (run / "logs" / "drone1.jsonl").exists()
    prepare_run_dir(run, force=True)
    assert sorted(p.name for p in run.iterdir()) == [RUN_MARKER]


def test_an_empty_or_new_folder_is_used_and_marked(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    prepare_run_dir(tmp_path / "empty", force=False)
    prepare_run_dir(tmp_path / "new" / "run", force=False)
    assert (tmp_path / "empty" / RUN_MARKER).is_file()
    assert (tmp_path / "new" / "run" / RUN_MARKER).is_file()


def test_a_file_or_a_link_to_a_run_is_not_replaced(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("data\n")
    with pytest.raises(ConfigError, match="not a directory"):
        prepare_run_dir(tmp_path / "file", force=True)
    prepare_run_dir(tmp_path / "run", force=False)
    (tmp_path / "link").symlink_to(tmp_path / "run")
    with pytest.raises(ConfigError, match="symbolic link"):
        prepare_run_dir(tmp_path / "link", force=True)
    assert (tmp_path / "file").read_text() == "data\n"
    assert (tmp_path / "run" / RUN_MARKER).is_file()


def test_the_command_refuses_in_one_line_with_a_non_zero_exit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _user_folder(tmp_path / "home")
    code = cli.main(["simulate", "--out", str(tmp_path / "home"), "--force"])
    err = capsys.readouterr().err
    assert code != 0
    assert len(err.strip().splitlines()) == 1
    assert "refusing" in err and "nothing deleted" in err
    assert _contents(tmp_path / "home") == before


# ---------------------------------------------------------------------- scripts/mission.sh
def _dry_run(*args: str, cwd: Path = REPO) -> str:
    result = subprocess.run(
        [str(SCRIPTS / "mission.sh"), *args],
        env={**os.environ, "MISSION_DRY_RUN": "1"},
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    return result.stdout.strip()


def test_mission_sh_takes_the_run_directory_anywhere_and_defaults_to_run() -> None:
    base = "groundstation simulate --scenario paper --out"
    assert _dry_run() == f"{base} run"
    assert _dry_run("--drones", "6") == f"{base} run --drones 6"
    assert _dry_run("run2", "--drones", "6") == f"{base} run2 --drones 6"
    assert _dry_run("--drones", "6", "run2") == f"{base} run2 --drones 6"
    assert _dry_run("--drones=6", "run2", "--speedup", "2") == (
        f"{base} run2 --drones=6 --speedup 2"
    )
    assert _dry_run("--out", "run3", "--drones", "6") == f"{base} run3 --drones 6"


def test_mission_sh_passes_force_only_for_a_run_it_made(tmp_path: Path) -> None:
    _user_folder(tmp_path / "mine")
    prepare_run_dir(tmp_path / "old", force=False)
    assert "--force" not in _dry_run(str(tmp_path / "mine")).split()
    assert "--force" in _dry_run(str(tmp_path / "old")).split()


def test_mission_sh_dot_refuses_and_deletes_nothing(tmp_path: Path) -> None:
    """`scripts/mission.sh .` in a copy of a repository (scripts and a pyproject, and a fake
    venv whose `groundstation` is the real one): refused, every file still there."""
    repo = tmp_path / "repo"
    (repo / "scripts").mkdir(parents=True)
    for name in ("mission.sh", "setup.sh"):
        shutil.copy2(SCRIPTS / name, repo / "scripts" / name)
    (repo / "pyproject.toml").write_text("[project]\nname = 'copy'\n")
    (repo / "README.md").write_text("a repository\n")
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").symlink_to(sys.executable)
    digest = subprocess.run(
        ["sha256sum", str(repo / "pyproject.toml")], capture_output=True, text=True, check=True
    ).stdout.split()[0]
    (venv / ".sar-installed").write_text(digest + "\n")
    tool = venv / "bin" / "groundstation"
    tool.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m groundstation.cli "$@"\n')
    tool.chmod(0o755)
    before = _contents(repo)
    result = subprocess.run(
        [str(repo / "scripts" / "mission.sh"), ".", "--drones", "2"],
        env={**os.environ, "SAR_VENV": str(venv)},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode != 0
    assert "refusing" in result.stderr, result.stderr
    assert _contents(repo) == before
