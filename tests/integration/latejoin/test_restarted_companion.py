"""A real companion that joins a mission whose survivor is already identified (a companion
restarted mid-mission, as far as the swarm can tell: a new process, a new session, its seqs and
memory gone): it learns the target from a teammate's answer and, when its camera sees the
survivor on its patrol, does not announce it as new. The companion and its stub vehicle are
real processes (MAVLink and zenoh on loopback); the teammate is a DroneComms in this process.
The control: the same flight with a teammate that knows nothing, and the survivor is announced."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
import yaml

from companion.comms import DroneComms
from groundstation.processes import free_port
from swarmcore.bus import Bus, BusConfig
from swarmcore.clock import ScaledClock
from swarmcore.wire import AlertKind, Keys, Phase, TargetAlert, make_target_id
from tests.support.comms import ep, running
from tests.support.flight import Drone, Swarm
from tests.support.keys import drone_auth
from tests.support.plans import make_plan
from tests.support.states import drone_state, target_alert
from tests.support.waits import wait_until_async

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(180)]
MISSION = "relearn"
T1 = make_target_id(1, 1)


def seen_frames(swarm: Swarm) -> int:
    ticks = [r for r in swarm.flight_log(1) if r.get("kind") == "tick"]
    return sum(1 for r in ticks if r.get("detections"))


@pytest.mark.parametrize("teammate_knows", [True, False], ids=["learned", "control"])
async def test_a_restarted_companion_learns_the_identified_target_and_does_not_alert_it(
    tmp_path: Path, teammate_knows: bool,
) -> None:
    work = tmp_path / "work"
    plan = make_plan(work, drones=2, launch_m=[(10.0, -15.0), (110.0, -15.0)],
                     mission_id=MISSION)
    trajectory = plan.drone(1).trajectory
    (x_m, y_m, _, _), _ = trajectory.sample(
        trajectory.start_time_s + 0.3 * (trajectory.end_time_s - trajectory.start_time_s))
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump({
        "seed": 3, "targets": [{"name": "survivor", "x_m": x_m, "y_m": y_m}],
        "false_positive_rate": 0.0, "position_noise_m": 0.5,
    }))
    swarm = Swarm(tmp_path, work / "plan",
                  [Drone(1, "px4", companion_args=["--scenario", str(scenario)])])
    config = BusConfig(listen=[ep(free_port(socket.SOCK_STREAM))],
                       connect=[ep(swarm.zenoh_ports[1])])
    heard: list[TargetAlert] = []
    try:
        async with Bus.open(config) as bus:
            two = DroneComms(bus, Keys(MISSION), 2, ScaledClock(), state_rate_hz=10.0,
                             auth=drone_auth(work, MISSION, 2, [1, 2]))
            landed = drone_state(2, 110.0, -15.0, 0.0, phase=Phase.LANDED)
            async with running(two, landed):
                if teammate_knows:  # identified before drone 1's companion (re)starts: it
                    # hears nothing of it live
                    two.publish_alert(target_alert(2, AlertKind.IDENTIFIED, T1, x_m, y_m,
                                                   confidence=1.0, detector=1))
                swarm.start_stubs()
                swarm.start_companions()
                await wait_until_async("drone 1 asked drone 2 what it knows",
                                       lambda: two.answered_queries >= 1, 60.0, swarm.dead)
                await wait_until_async(
                    "drone 1's camera on the survivor for twice the frames of a detection",
                    lambda: seen_frames(swarm) >= 10 or bool(heard.extend(two.drain_alerts())
                                                             or heard),
                    120.0, swarm.dead, poll_s=0.2)
                heard.extend(two.drain_alerts())
    finally:
        swarm.group.stop_all()
    if not teammate_knows:
        assert [(a.kind, a.sender) for a in heard][:1] == [(AlertKind.SUSPECTED, 1)], heard
        assert "inspect" in swarm.phases(1)
        return
    output = swarm.companion_output(1)
    assert f"learned identified {T1} from drone 2" in output
    assert not swarm.events(1, "alert"), swarm.events(1, "alert")  # nothing announced ...
    assert "inspect" not in swarm.phases(1)  # ... nor inspected again
    assert not [a for a in heard if a.sender == 1]
