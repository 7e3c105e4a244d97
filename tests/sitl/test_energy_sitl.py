"""Return on energy and resume after a battery swap against a REAL ArduCopter SITL (skipped
without `ARDUPILOT_SITL_BIN`): the scenario of tests/integration/agent/test_energy_return.py
with the autopilot's own battery monitor instead of the stub's.

The SITL's default copter measures its motors' current (`BATT_MONITOR` 4, ~28 A in flight) and
counts the consumed charge against `BATT_CAPACITY`; its pack is the default 3300 mAh (7 min of
flight), which the small test field's patrol (~3 min) would fit. So the SITL boots with
`BATT_CAPACITY` 1250 (`-P`, a boot default): 2 min 41 s of flight, one swap in the lanes, and the
second sortie reaches the patrol's end with a margin. (`SIM_BATT_CAP_AH`, 0 by default, only
shapes the simulated voltage, `libraries/SITL/SIM_Battery.cpp`; the remaining % is
AP_BattMonitor's, from `BATT_CAPACITY`.) The stub test's 1150 mAh is on the edge here: on the
SITL the second sortie ran short again just after the coverage part (tau 75.8 of 90.5 s, the
coverage ends at 71.7 s) and ended `landed`, as designed, but left its progress file `flying`.
The swap is what a ground station does: MAV_CMD_BATTERY_RESET on a second
MAVLink link to the SITL (SERIAL1, TCP 5762 + 10 x instance), then the operator's RESUME.

    ARDUPILOT_SITL_BIN=.../build/sitl/bin/arducopter \
    ARDUPILOT_SITL_DEFAULTS=.../Tools/autotest/default_params/copter.parm \
        scripts/test.sh tests/sitl/test_energy_sitl.py -m sitl
"""

from __future__ import annotations

import asyncio
import json
import os
import time
from pathlib import Path
from typing import Any

import pytest

from groundstation.runlogs import RunLogs, coverage
from tests.integration.agent.test_energy_return import (
    MAV_CMD_BATTERY_RESET,
    last_tick,
    operator_resume,
)
from tests.sitl.test_real_autopilots import SPEEDUP, _binary, _start_in, _tcp_free
from tests.support.flight import Drone, Swarm, wait_until
from tests.support.plans import make_plan

pytestmark = [pytest.mark.sitl, pytest.mark.integration, pytest.mark.slow,
              pytest.mark.timeout(900)]

BATTERY_MAH = 1250.0  # BATT_CAPACITY at boot: at ~28 A 2 min 41 s; the mission needs ~3 min
EDGE_MAH = 1150.0  # the stub test's pack: on the SITL the second sortie ends after the coverage
LAND_BATTERY_FRAC = 0.12  # the companion's critical level (MissionConfig.land_battery_frac)


async def sitl_battery_reset(port: int, percentage: float = 100.0) -> list[dict[str, Any]]:
    """MAV_CMD_BATTERY_RESET (param1 mask, param2 %) on the SITL's TCP `port`, as a ground
    station does after a swap; returns what that link saw of the battery (SYS_STATUS,
    BATTERY_STATUS, COMMAND_ACK, STATUSTEXT) from a few seconds before to a few after."""
    from swarmcore.linkspec import parse_link
    from swarmcore.mavlink import MavlinkTransport, mavlink2

    seen: list[dict[str, Any]] = []
    last: dict[str, dict[str, Any]] = {}
    acked: int | None = None

    def note(msg: Any) -> None:
        kind = msg.get_type()
        if kind == "SYS_STATUS":
            fields = {"remaining": msg.battery_remaining, "current_cA": msg.current_battery,
                      "mV": msg.voltage_battery}
        elif kind == "BATTERY_STATUS":
            fields = {"id": msg.id, "remaining": msg.battery_remaining,
                      "consumed_mAh": msg.current_consumed, "current_cA": msg.current_battery}
        elif kind == "COMMAND_ACK":
            fields = {"command": msg.command, "result": msg.result}
        elif kind == "STATUSTEXT":
            fields = {"text": msg.text}
        else:
            return
        if last.get(kind) != fields or kind in ("COMMAND_ACK", "STATUSTEXT"):  # changes only
            last[kind] = fields
            seen.append({"wall_s": time.time(), "msg": kind, **fields})

    async def listen(seconds: float) -> None:
        try:
            async with asyncio.timeout(seconds):
                async for rx in gcs:
                    note(rx.msg)
        except TimeoutError:
            pass

    async with MavlinkTransport(parse_link(f"tcp:127.0.0.1:{port}"), system_id=255,
                                component_id=190) as gcs:
        gcs.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        for msg_id in (1, 147):  # SYS_STATUS, BATTERY_STATUS at 2 Hz on this link
            gcs.send(mavlink2.MAVLink_command_long_message(1, 1, 511, 0, msg_id, 500_000,
                                                           0, 0, 0, 0, 0))
        await listen(6.0 / SPEEDUP + 1.0)
        for confirmation in range(3):
            gcs.send(mavlink2.MAVLink_command_long_message(
                1, 1, MAV_CMD_BATTERY_RESET, confirmation, 0xFFFF, percentage, 0, 0, 0, 0, 0))
            try:
                async with asyncio.timeout(1.0):
                    async for rx in gcs:
                        note(rx.msg)
                        if (rx.msg.get_type() == "COMMAND_ACK"
                                and rx.msg.command == MAV_CMD_BATTERY_RESET):
                            acked = rx.msg.result
                            break
            except TimeoutError:
                continue
            break
        gcs.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        await listen(6.0 / SPEEDUP + 1.0)
    assert acked is not None, f"no COMMAND_ACK for MAV_CMD_BATTERY_RESET: {seen}"
    assert acked == 0, f"BATTERY_RESET refused ({acked}): {seen}"
    return seen


@pytest.mark.parametrize("battery_mah", [
    BATTERY_MAH,
    EDGE_MAH,  # a second low-energy return after the coverage part: finished, nothing to resume
])
def test_arducopter_sitl_returns_on_energy_waits_for_the_swap_and_resumes_where_it_stopped(
    tmp_path: Path, unused_tcp_port: int, battery_mah: float
) -> None:
    binary = _binary("ARDUPILOT_SITL_BIN", "ArduCopter SITL binary")
    defaults = os.environ.get("ARDUPILOT_SITL_DEFAULTS") or str(
        binary.parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
    )
    make_plan(tmp_path, launch_m=[(10.0, -15.0)], mission_id="energy")
    swarm = Swarm(tmp_path, tmp_path / "plan", [Drone(1, "ardupilot")], speedup=SPEEDUP)
    instance = next(i for i in range(1, 50) if _tcp_free(5760 + 10 * i))
    port = 5760 + 10 * instance
    swarm.drones[1].companion_link = f"tcp:127.0.0.1:{port}"
    run = tmp_path / "sitl"
    run.mkdir()
    progress_file = swarm.logs / "state" / "progress_drone1.json"
    record: dict[str, Any] = {}
    try:
        _start_in(swarm.group, run, "sitl", [
            str(binary), "--model", "+", "--speedup", str(SPEEDUP), "--defaults", defaults,
            f"-I{instance}", "--home", swarm.home_of(swarm.drones[1]) + ",0",
            "-P", f"BATT_CAPACITY={battery_mah:g}",
        ])
        wait_until("the SITL's MAVLink port", lambda: not _tcp_free(port), 60.0)
        swarm.start_companion(1)
        swarm.wait_until("await_swap", lambda: swarm.phase(1) == "await_swap", timeout_s=300.0)
        ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
        returned = [e for e in swarm.events(1, "phase_change") if e["detail"] == "return"]
        assert returned and returned[0]["reason"].startswith("low energy: "), returned
        at_return = [r for r in ticks if r["wall_s"] <= returned[0]["wall_s"]][-1]
        record["battery_at_return"] = at_return["battery"]
        landed = [e for e in swarm.events(1, "phase_change") if e["detail"] == "await_swap"]
        at_landing = [r for r in ticks if r["wall_s"] <= landed[0]["wall_s"]][-1]
        record["battery_at_landing"] = at_landing["battery"]
        assert at_landing["battery"] > LAND_BATTERY_FRAC, record  # landed with charge left
        tau_break_s = max(r["patrol_t_s"] for r in ticks if r["patrol_t_s"] is not None)
        record["tau_break_s"] = tau_break_s
        window = swarm.plan.drone(1).patrol_window_s
        assert window is not None
        assert window[0] < tau_break_s < window[1] - 8.0, (tau_break_s, window)  # in the lanes
        swarm.wait_until("progress on disk", lambda: progress_file.exists()
                         and json.loads(progress_file.read_text())["status"] == "await_swap",
                         timeout_s=10.0)
        assert json.loads(progress_file.read_text())["tau_s"] == pytest.approx(tau_break_s,
                                                                               abs=0.5)
        time.sleep(10.0 / SPEEDUP)  # a fresh battery is not a reason to start the motors
        record["reset_link"] = asyncio.run(sitl_battery_reset(port + 2))  # SERIAL1
        swarm.wait_until("fresh battery", lambda: (last_tick(swarm).get("battery") or 0.0)
                         >= 0.99, timeout_s=20.0)
        assert swarm.phase(1) == "await_swap"
        resumed_s = time.time()
        asyncio.run(operator_resume(swarm, unused_tcp_port))
        assert swarm.companion_exit(1, 400.0) == 0, swarm.companion_output(1)[-3000:]
    finally:
        swarm.group.stop_all()
        (tmp_path / "record.json").write_text(json.dumps(record, indent=1, default=str))
    phases = swarm.phases(1)
    record["phases"] = [(e["t_s"], e["previous"], e["detail"], e["reason"])
                        for e in swarm.events(1, "phase_change")]
    (tmp_path / "record.json").write_text(json.dumps(record, indent=1, default=str))
    assert phases == ["takeoff", "patrol", "return", "land", "await_swap",
                      "takeoff", "patrol", "return", "land", "landed"], phases
    after = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"
             and r["wall_s"] > resumed_s and r["patrol_t_s"] is not None]
    assert after and min(r["patrol_t_s"] for r in after) >= tau_break_s - 0.5  # not from 0
    covered, by_region = coverage(RunLogs(tmp_path, speedup=SPEEDUP))
    assert covered >= 0.995 and by_region["1"] >= 0.995, (covered, by_region)
    assert json.loads(progress_file.read_text())["status"] == "finished"
