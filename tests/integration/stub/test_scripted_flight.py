"""scripts/scripted_flight.py, the stub's smoke flight with a plain pymavlink client, runs end to
end."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "scripted_flight.py"

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_scripted_flight_flies_a_square_and_lands(tmp_path, autopilot):
    # 3x, not more: the script pauses its setpoints while it waits for a COMMAND_ACK, and PX4
    # returns (AUTO.RTL) 1.3 simulated seconds after the last one (0.43 s of wall time here)
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(out), "--autopilot", autopilot,
         "--speedup", "3"],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "SCRIPTED SMOKE FLIGHT" in result.stdout
    truth = out / "truth_vehicle1.jsonl"
    assert f"truth log: {truth}" in result.stdout
    records = [json.loads(line) for line in truth.read_text().splitlines()]
    assert max(-r["down_m"] for r in records) == pytest.approx(5.0, abs=1.0)
    # the square: about 10 m north and 10 m east at its far corner, and back
    assert max(r["north_m"] for r in records) == pytest.approx(10.0, abs=1.5)
    assert max(r["east_m"] for r in records) == pytest.approx(10.0, abs=1.5)
    final = records[-1]
    assert final["landed"] and not final["armed"]
    assert math.hypot(final["north_m"], final["east_m"]) < 2.0


def test_scripted_flight_bad_out_is_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = subprocess.run([sys.executable, str(SCRIPT), "--out", str(blocker)],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
