"""Bad operator input to the distribution and operating commands: a one-line error, non-zero
exit, and nothing opened or sent."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.cli import main
from swarmcore.plan import save_plan
from tests.unit.distribution.plans import make_plan


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_distribute_missing_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["distribute", str(tmp_path / "nope")]) == 1
    assert error_line(capsys).startswith("groundstation distribute: error: cannot read plan")


def test_distribute_unknown_drone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_plan(make_plan(2), tmp_path / "plan.yaml")
    assert main(["distribute", str(tmp_path), "--drones", "1,7"]) == 1
    assert error_line(capsys) == (
        "groundstation distribute: error: --drones '1,7': the plan has drones [1, 2]"
    )


@pytest.mark.parametrize("args", [["--timeout", "0"], ["--resend", "-1"]])
def test_distribute_bad_times(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str]
) -> None:
    save_plan(make_plan(1), tmp_path / "plan.yaml")
    assert main(["distribute", str(tmp_path), *args]) == 1
    assert "must be positive" in error_line(capsys)


def test_distribute_bad_endpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_plan(make_plan(1), tmp_path / "plan.yaml")
    assert main(["distribute", str(tmp_path), "--connect", "nonsense"]) == 1
    assert "is not PROTO/ADDRESS:PORT" in error_line(capsys)


@pytest.mark.parametrize("command", ["start", "abort", "return", "monitor"])
def test_mission_id_needed_once(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command]) == 1
    assert error_line(capsys) == (
        f"groundstation {command}: error: give PLAN_DIR or --mission (one of them)"
    )


def test_bad_mission_id(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["abort", "--mission", "a/b"]) == 1
    assert "mission id 'a/b' must match" in error_line(capsys)


def test_start_at_and_in_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["start", "--mission", "m1", "--at", "1", "--in", "2"])
    assert info.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_return_to_a_drone_not_in_the_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    save_plan(make_plan(2), tmp_path / "plan.yaml")
    assert main(["return", str(tmp_path), "--drone", "5"]) == 1
    assert error_line(capsys) == (
        "groundstation return: error: --drone [5]: the plan has drones [1, 2]"
    )


def test_monitor_bad_duration(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["monitor", "--mission", "m1", "--duration", "0"]) == 1
    assert "must be positive" in error_line(capsys)
