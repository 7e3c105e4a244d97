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
    # The square is four 5 s legs at 2 m/s, timed, not closed on the position, so it is as
    # large as the autopilot's velocity response lets it be (docs/stub.md, "Velocity
    # response"). ArduCopter GUIDED (jerk-limited; 18.3 m in 10 s at 2 m/s, SITL and stub) flies
    # about 10 m a side and lands 0.4 m from home. PX4 OFFBOARD's velocity PID against the SIH
    # drag (1.62 m/s after 5 s of a 2 m/s step, SITL 1.66) covers 6.7 m in a leg and carries on
    # into the next: the far corner is about 8.6 m north and east, and the vehicle lands about
    # 1.9 m from home (the calibrated model run through the same legs). A stub that ignored
    # the setpoints would not leave home; an ideal one would fly 10 m and close the square.
    side_m, off_home_m = (8.6, 1.9) if autopilot == "px4" else (10.1, 0.4)
    assert max(r["north_m"] for r in records) == pytest.approx(side_m, abs=1.0)
    assert max(r["east_m"] for r in records) == pytest.approx(side_m, abs=1.0)
    final = records[-1]
    assert final["landed"] and not final["armed"]
    assert math.hypot(final["north_m"], final["east_m"]) == pytest.approx(off_home_m, abs=0.8)


def test_scripted_flight_bad_out_is_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = subprocess.run([sys.executable, str(SCRIPT), "--out", str(blocker)],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
