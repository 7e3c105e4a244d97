"""Never fight the pilot (companion.ownership against real stub processes): the companion's own
stall is retaken, a bounded number of times; after a link outage that found the vehicle in RTL,
it stays in RTL; a mode change from a ground station is never overridden."""

from __future__ import annotations

import asyncio
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from groundstation.processes import free_port
from tests.support.flight import Swarm, solo_swarms
from tests.support.keys import gs_signer
from tests.support.plans import make_plan

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

SPEEDUP = 5.0


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A field large enough for a minute of patrol (300 m x 120 m, one drone)."""
    work = tmp_path_factory.mktemp("plan")
    make_plan(work, launch_m=[(10.0, -15.0)], width_m=300.0, height_m=120.0, mission_id="pilot")
    return work / "plan"


@pytest.fixture
def solo(tmp_path: Path, plan_dir: Path) -> Iterator[Callable[..., Swarm]]:
    with solo_swarms(tmp_path, plan_dir, SPEEDUP) as make:
        yield make


def control_events(swarm: Swarm) -> list[str]:
    return [str(e["detail"]) for e in swarm.events(1, "control")]


def modes_after(swarm: Swarm, wall_s: float) -> list[str]:
    return [r["mode"] for r in swarm.truth(1) if r["wall_s"] > wall_s]


def test_our_own_stall_is_retaken_a_bounded_number_of_times(solo: Callable[..., Swarm]) -> None:
    """PX4 with COM_OBL_RC_ACT = Hold (deploy/px4-params.txt): each freeze of the companion
    (2.5 s of vehicle time without setpoints) makes the vehicle hold; the companion takes it
    back, at most 3 times a minute (vehicle time), then leaves it holding."""
    swarm = solo("px4")  # deploy/'s parameters: COM_OBL_RC_ACT = Hold
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    companion = swarm.group.children["companion1"].process
    for _ in range(5):  # five stalls within 60 s of vehicle time (12 s of wall time)
        companion.send_signal(signal.SIGSTOP)
        time.sleep(2.5 / SPEEDUP)
        companion.send_signal(signal.SIGCONT)
        time.sleep(7.0 / SPEEDUP)
    time.sleep(5.0 / SPEEDUP)
    events = control_events(swarm)
    retakes = [e for e in events if e.endswith("taking control (failsafe)")]
    stalls = [e for e in events if e.startswith("failsafe hold after our setpoint stall")]
    assert len(retakes) == 3 and len(stalls) >= 4, events  # the 5th may find it still holding
    assert not any(e.startswith("mode") and "not ours" in e for e in events), events
    assert swarm.truth(1)[-1]["mode"] == "AUTO.LOITER"  # the fourth stall's hold is left alone


def test_after_a_link_outage_that_found_it_in_rtl_the_vehicle_stays_in_rtl(
    solo: Callable[..., Swarm],
) -> None:
    """PX4 with its default parameters and no RC: the outage stops the setpoints, the vehicle
    goes AUTO.RTL; once the link is back the companion reads the mode and leaves it alone."""
    swarm = solo("px4", deploy_params=False)
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    stub = swarm.group.children["stub1"].process
    stub.send_signal(signal.SIGSTOP)
    try:
        swarm.wait_until("link lost", lambda: swarm.phase(1) == "link_lost", timeout_s=30.0)
    finally:
        stub.send_signal(signal.SIGCONT)
    back_s = time.time()
    assert swarm.companion_exit(1) == 0
    modes = modes_after(swarm, back_s + 1.0)
    assert modes and "OFFBOARD" not in modes and "AUTO.RTL" in modes
    assert any("mode rtl not ours" in e for e in control_events(swarm))
    assert "taking control (pilot)" not in control_events(swarm)
    assert "landed (pilot had control)" in swarm.companion_output(1)


# DO_SET_MODE as a ground station sends it: (base mode, custom main / mode number, sub mode).
GCS_MODES = {
    "px4": {"hold": (1, 4, 3), "position": (1, 3, 0), "rtl": (1, 4, 5), "land": (1, 4, 6)},
    "ardupilot": {"hold": (1, 5, 0), "position": (1, 16, 0), "rtl": (1, 6, 0), "land": (1, 9, 0)},
}
TRUTH_MODE = {
    "px4": {"hold": "AUTO.LOITER", "position": "POSCTL", "rtl": "AUTO.RTL", "land": "AUTO.LAND"},
    "ardupilot": {"hold": "LOITER", "position": "POSHOLD", "rtl": "RTL", "land": "LAND"},
}
OURS = {"px4": "OFFBOARD", "ardupilot": "GUIDED"}
QUICK_BOOT = ["--ready-after-s", "5", "--prearm-after-s", "5"]  # boot timing is tested elsewhere


async def gcs_set_mode(port: int, autopilot: str, mode: str) -> None:
    """A ground station on the stub's second link switches the vehicle's mode (MAVLink 2 on
    loopback, as QGroundControl does)."""
    from swarmcore.linkspec import parse_link
    from swarmcore.mavlink import MavlinkTransport, mavlink2

    base, custom, sub = GCS_MODES[autopilot][mode]
    async with MavlinkTransport(parse_link(f"udpout:127.0.0.1:{port}"), system_id=255,
                                component_id=190) as gcs:
        gcs.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # a GCS (type 6)
        for confirmation in range(3):  # as a GCS does until it sees the ACK
            gcs.send(mavlink2.MAVLink_command_long_message(
                1, 1, 176, confirmation, base, custom, sub, 0, 0, 0, 0))
            try:
                async with asyncio.timeout(1.0):
                    async for rx in gcs:
                        if rx.msg.get_type() == "COMMAND_ACK" and rx.msg.command == 176:
                            assert rx.msg.result == 0
                            return
            except TimeoutError:
                continue
    pytest.fail(f"no COMMAND_ACK for DO_SET_MODE {mode}")


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("mode", ["hold", "position", "rtl", "land"])
def test_a_ground_station_mode_change_is_never_overridden(
    solo: Callable[..., Swarm], autopilot: str, mode: str
) -> None:
    port = free_port()
    swarm = solo(autopilot, stub_args=["--gcs-link", f"udpin:127.0.0.1:{port}", *QUICK_BOOT])
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol", timeout_s=120.0)
    switched_s = time.time()
    asyncio.run(gcs_set_mode(port, autopilot, mode))
    swarm.wait_until("the pilot's mode", lambda: swarm.truth(1)[-1]["mode"]
                     == TRUTH_MODE[autopilot][mode], timeout_s=10.0)
    time.sleep(15.0 / SPEEDUP)  # 15 s of vehicle time: five retake spacings
    modes = modes_after(swarm, switched_s + 0.5)
    assert modes and OURS[autopilot] not in modes, modes
    events = control_events(swarm)
    assert any(e.startswith("mode") and "not ours" in e for e in events), events
    assert events[-1].startswith("mode"), events  # nothing asked after the takeover
    ticks = [r for r in swarm.flight_log(1)
             if r.get("kind") == "tick" and r["wall_s"] > switched_s + 0.5]
    assert all(r["command"] is None for r in ticks), "setpoints streamed to a pilot's vehicle"


def test_resume_hands_the_vehicle_back_and_the_patrol_goes_on(
    solo: Callable[..., Swarm], unused_tcp_port: int
) -> None:
    from groundstation.operate import command_message, send_command
    from swarmcore.bus import Bus, BusConfig
    from swarmcore.wire import CommandKind, Keys

    port = free_port()
    swarm = solo("px4", stub_args=["--gcs-link", f"udpin:127.0.0.1:{port}", *QUICK_BOOT])
    swarm.start_stubs()
    swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol", timeout_s=120.0)
    asyncio.run(gcs_set_mode(port, "px4", "hold"))
    swarm.wait_until("hold", lambda: swarm.truth(1)[-1]["mode"] == "AUTO.LOITER", timeout_s=10.0)
    time.sleep(1.0)
    config = BusConfig(listen=[f"tcp/127.0.0.1:{unused_tcp_port}"],
                       connect=[f"tcp/127.0.0.1:{swarm.zenoh_ports[1]}"])

    async def resume() -> None:
        async with Bus.open(config) as bus:
            report = await send_command(bus, Keys("pilot"), command_message(CommandKind.RESUME),
                                        signer=gs_signer(swarm.plan_dir.parent),
                                        drones=[1], expect=[1])
            assert report.seen == [1]

    resumed_s = time.time()
    asyncio.run(resume())
    swarm.wait_until("OFFBOARD again", lambda: "OFFBOARD" in modes_after(swarm, resumed_s),
                     timeout_s=15.0)
    assert any(e.startswith("resume: taking control") for e in control_events(swarm))
    time.sleep(10.0 / SPEEDUP)
    ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
    assert ticks[-1]["phase"] == "patrol" and ticks[-1]["command"] is not None  # flying on
    patrol_t = [r["patrol_t_s"] for r in ticks if r["wall_s"] > resumed_s and r["patrol_t_s"]]
    assert patrol_t and patrol_t[-1] > patrol_t[0] + 5.0  # the patrol clock runs again
