"""Return on energy and resume after a battery swap, against a real stub process (ArduPilot):
a pack too small for the patrol, the drone goes home on its measured consumption, lands and
waits; the test swaps the battery as a ground station does (MAV_CMD_BATTERY_RESET on the GCS
link), the operator resumes, the drone flies back to where it broke off and finishes. Coverage
is measured by the report's own function on the flown poses."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest

from groundstation.processes import free_port
from groundstation.runlogs import RunLogs, coverage
from tests.support.flight import Drone, Swarm
from tests.support.keys import gs_signer
from tests.support.plans import make_plan

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]

SPEEDUP = 5.0
BATTERY_MAH = 1150.0  # at ~28 A: 2 min 28 s; the mission needs ~3 min: one swap, in the lanes
QUICK_BOOT = ["--ready-after-s", "5", "--prearm-after-s", "5"]  # boot timing is tested elsewhere
MAV_CMD_BATTERY_RESET = 42651  # ardupilotmega; param1 battery mask, param2 percentage


async def gcs_battery_reset(port: int, percentage: float = 100.0) -> None:
    """A ground station resets the battery monitor after a swap, as Mission Planner does: every
    battery in the mask (param1 is a uint16 mask in ArduPilot's handle_command_battery_reset)."""
    from swarmcore.linkspec import parse_link
    from swarmcore.mavlink import MavlinkTransport, mavlink2

    async with MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=255,
                                component_id=190) as gcs:
        gcs.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        for confirmation in range(3):
            gcs.send(mavlink2.MAVLink_command_long_message(
                1, 1, MAV_CMD_BATTERY_RESET, confirmation, 0xFFFF, percentage, 0, 0, 0, 0, 0))
            try:
                async with asyncio.timeout(1.0):
                    async for rx in gcs:
                        if (rx.msg.get_type() == "COMMAND_ACK"
                                and rx.msg.command == MAV_CMD_BATTERY_RESET):
                            assert rx.msg.result == 0, f"BATTERY_RESET refused ({rx.msg.result})"
                            return
            except TimeoutError:
                continue
    pytest.fail("no COMMAND_ACK for MAV_CMD_BATTERY_RESET")


def last_tick(swarm: Swarm) -> dict[str, object]:
    ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
    return ticks[-1] if ticks else {}


async def operator_resume(swarm: Swarm, listen_port: int) -> None:
    from groundstation.operate import command_message, send_command
    from swarmcore.bus import Bus, BusConfig
    from swarmcore.wire import CommandKind, Keys

    config = BusConfig(listen=[f"tcp/127.0.0.1:{listen_port}"],
                       connect=[f"tcp/127.0.0.1:{swarm.zenoh_ports[1]}"])
    async with Bus.open(config) as bus:
        report = await send_command(bus, Keys("energy"), command_message(CommandKind.RESUME),
                                    signer=gs_signer(swarm.plan_dir.parent),
                                    drones=[1], expect=[1])
        assert report.seen == [1]


def test_returns_on_energy_waits_for_the_swap_resumes_where_it_stopped_and_covers_all(
    tmp_path: Path, unused_tcp_port: int
) -> None:
    make_plan(tmp_path, launch_m=[(10.0, -15.0)], mission_id="energy")
    gcs_port = free_port()
    drone = Drone(1, "ardupilot", stub_args=[
        "--battery-mah", f"{BATTERY_MAH:g}", "--gcs-link", f"udpin:127.0.0.1:{gcs_port}",
        *QUICK_BOOT,
    ])
    swarm = Swarm(tmp_path, tmp_path / "plan", [drone], speedup=SPEEDUP)
    progress_file = swarm.logs / "state" / "progress_drone1.json"
    try:
        swarm.start_stubs()
        swarm.start_companions()
        swarm.wait_until("await_swap", lambda: swarm.phase(1) == "await_swap", timeout_s=150.0)
        returned = [e for e in swarm.events(1, "phase_change") if e["detail"] == "return"]
        assert returned and returned[0]["reason"].startswith("low energy: "), returned
        ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
        tau_break_s = max(r["patrol_t_s"] for r in ticks if r["patrol_t_s"] is not None)
        window = swarm.plan.drone(1).patrol_window_s
        assert window is not None
        assert window[0] < tau_break_s < window[1] - 8.0, (tau_break_s, window)  # in the lanes
        swarm.wait_until("progress on disk", lambda: progress_file.exists()
                         and json.loads(progress_file.read_text())["status"] == "await_swap",
                         timeout_s=10.0)
        saved = json.loads(progress_file.read_text())
        assert saved["tau_s"] == pytest.approx(tau_break_s, abs=0.5)
        swarm.wait_until("disarmed", lambda: not swarm.truth(1)[-1]["armed"], timeout_s=30.0)
        time.sleep(10.0 / SPEEDUP)  # a fresh battery is not a reason to start the motors
        asyncio.run(gcs_battery_reset(gcs_port))
        swarm.wait_until("fresh battery", lambda: (last_tick(swarm).get("battery") or 0.0)
                         >= 0.99, timeout_s=20.0)
        assert swarm.phase(1) == "await_swap" and not swarm.truth(1)[-1]["armed"]
        resumed_s = time.time()
        asyncio.run(operator_resume(swarm, unused_tcp_port))
        assert swarm.companion_exit(1, 200.0) == 0
    finally:
        swarm.group.stop_all()
    phases = swarm.phases(1)
    assert phases == ["takeoff", "patrol", "return", "land", "await_swap",
                      "takeoff", "patrol", "return", "land", "landed"], phases
    after = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"
             and r["wall_s"] > resumed_s and r["patrol_t_s"] is not None]
    assert after and min(r["patrol_t_s"] for r in after) >= tau_break_s - 0.5  # not from 0
    assert json.loads(progress_file.read_text())["status"] == "finished"
    covered, by_region = coverage(RunLogs(tmp_path))
    assert covered >= 0.995 and by_region["1"] >= 0.995, (covered, by_region)
