"""`groundstation keys` and the signing commands' key handling: the key pair's files and
modes, no silent overwrite, and a missing or exposed key as a one-line error before anything
is sent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from groundstation.cli import main
from swarmcore.auth import PRIVATE_KEY_FILE, PUBLIC_KEY_FILE, default_key_dir
from swarmcore.plan import save_plan
from tests.unit.distribution.plans import make_plan


def test_init_writes_a_0600_key_and_prints_the_public_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key_dir = tmp_path / "gs"
    assert main(["keys", "init", "--dir", str(key_dir)]) == 0
    public = (key_dir / PUBLIC_KEY_FILE).read_text().strip()
    assert public in capsys.readouterr().out
    assert os.stat(key_dir / PRIVATE_KEY_FILE).st_mode & 0o777 == 0o600
    assert os.stat(key_dir).st_mode & 0o077 == 0
    assert main(["keys", "show", "--dir", str(key_dir)]) == 0
    assert capsys.readouterr().out.strip() == public
    assert main(["keys", "init", "--dir", str(key_dir)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists" in err[0] and "--force" in err[0]
    assert (key_dir / PUBLIC_KEY_FILE).read_text().strip() == public  # untouched
    assert main(["keys", "init", "--dir", str(key_dir), "--force"]) == 0
    assert (key_dir / PUBLIC_KEY_FILE).read_text().strip() != public


def test_the_default_key_dir_follows_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert default_key_dir() == tmp_path / "sar-swarm"


@pytest.mark.parametrize("command", [["abort"], ["start"], ["distribute"]])
def test_signing_commands_need_a_private_key_nobody_else_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    save_plan(make_plan(1), tmp_path / "plan.yaml")
    key_dir = tmp_path / "gs"
    argv = [*command, str(tmp_path), "--key-dir", str(key_dir)]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "keys init" in err[0], err
    assert main(["keys", "init", "--dir", str(key_dir)]) == 0
    os.chmod(key_dir / PRIVATE_KEY_FILE, 0o640)
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "chmod 600" in err[0], err


def test_companion_gs_key_that_is_not_a_key_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from companion.cli import main as companion

    bad = tmp_path / "gs.pub"
    bad.write_text("not a key\n")
    argv = ["--sysid", "1", "--link", "udpin:127.0.0.1:1", "--gs-key", str(bad)]
    assert companion(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"companion: {bad}: not hex (expected 64 hex digits)"]
    assert companion([*argv[:-1], str(tmp_path / "missing.pub")]) == 2
    assert "cannot read the ground station key" in capsys.readouterr().err


def test_companion_takes_the_ground_station_key_and_its_node_key_from_its_configuration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`gs_key_file` and `node_key_file` in the configuration file, as deploy/ ships them: the
    plan flown trusts that key, whatever key the plan names; a missing node key is one line."""
    import argparse

    from companion.cli import _parser, build
    from companion.cli import main as companion
    from swarmcore.auth import generate_key_pair
    from tests.support.keys import node_key_args
    from tests.support.plans import make_plan

    make_plan(tmp_path / "work")  # names the key of work/keys
    public = generate_key_pair(tmp_path / "gs")
    node_key = node_key_args(tmp_path / "work", 1)[1]
    config = tmp_path / "companion.yaml"
    config.write_text(f"sysid: 1\nlink: udpin:127.0.0.1:1\nplan: {tmp_path / 'work' / 'plan'}\n"
                      f"gs_key_file: {tmp_path / 'gs' / 'gs_ed25519.pub'}\n"
                      f"node_key_file: {node_key}\n")
    args: argparse.Namespace = _parser().parse_args(["--config", str(config)])
    agent_config, plan = build(args)
    assert plan is not None and plan.ground_station_key == public
    assert agent_config.node_key_path() == Path(node_key)
    config.write_text(config.read_text().replace(node_key, str(tmp_path / "none.key")))
    assert companion(["--config", str(config)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"companion: no node key {tmp_path / 'none.key'}")
