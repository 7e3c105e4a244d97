"""The agent's vehicle requests and its control-loss policy, against a fake vehicle (unit tier:
the real adapter against a real stub is in tests/integration/agent)."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from companion.agent import Agent
from companion.config import AgentConfig
from companion.mission.types import MissionOutput, VehicleRequest
from companion.vehicle import FlightMode
from companion.vehicle.autopilot import Autopilot
from swarmcore.clock import ManualClock
from swarmcore.errors import CommandRejected
from swarmcore.plan import Plan, load_plan
from swarmcore.wire import Phase

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> Plan:
    out = tmp_path_factory.mktemp("plan") / "plan"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli",
            "plan",
            "--area",
            str(DATA / "area_paper_600x100.geojson"),
            "--drones",
            "3",
            "--out",
            str(out),
            "--quiet",
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return load_plan(out / "plan.yaml")


class FakeState:
    def __init__(self, mode: FlightMode, armed: bool = False, in_air: bool = False) -> None:
        self.mode, self.armed, self.in_air = mode, armed, in_air


class FakeClock(ManualClock):
    rate_known = True


class FakeVehicle:
    """Answers like an autopilot that refuses to arm."""

    def __init__(self) -> None:
        self.autopilot = Autopilot.PX4
        self.clock = FakeClock(5.0)
        self.calls: list[str] = []
        self.current = FakeState(FlightMode.HOLD)

    def state(self) -> FakeState:
        return self.current

    async def wait_ready(self, timeout_s: float) -> None:
        self.calls.append("wait_ready")

    async def wait_for(self, predicate: Any, timeout_s: float, what: str) -> None:
        assert predicate(), what

    async def start_offboard(self) -> None:
        self.calls.append("start_offboard")
        self.current = FakeState(FlightMode.OFFBOARD)

    async def arm(self) -> None:
        self.calls.append("arm")
        raise CommandRejected(400, 1, "MAV_RESULT_TEMPORARILY_REJECTED")


def make_agent(tmp_path: Path, plan: Plan) -> tuple[Agent, FakeVehicle]:
    config = AgentConfig(sysid=1, link="udpin:127.0.0.1:14999", log_dir=tmp_path)
    agent = Agent(config, plan)
    fake = FakeVehicle()
    agent.vehicle = fake  # type: ignore[assignment]
    return agent, fake


def logged(tmp_path: Path, what: str) -> list[dict[str, Any]]:
    lines = (tmp_path / "drone1.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r.get("what") == what]


async def test_a_rejected_arm_is_reported_counted_and_leaves_no_control(
    tmp_path: Path, plan: Plan
) -> None:
    agent, fake = make_agent(tmp_path, plan)
    executor = asyncio.create_task(agent._executor())
    agent._request(VehicleRequest.TAKE_CONTROL)
    for _ in range(100):
        if agent.counters.request_failures:
            break
        await asyncio.sleep(0.01)
    executor.cancel()
    with pytest.raises(asyncio.CancelledError):
        await executor
    agent.log.close()
    assert fake.calls == ["wait_ready", "start_offboard", "arm"]
    assert agent.counters.request_failures == 1
    assert not agent.granted
    [event] = logged(tmp_path, "vehicle")
    assert "take_control: failed" in event["detail"] and "rejected" in event["detail"]
    assert VehicleRequest.TAKE_CONTROL not in agent._busy  # may be asked again


def test_the_autopilots_hold_is_taken_back_but_a_pilots_mode_is_not(
    tmp_path: Path, plan: Plan
) -> None:
    agent, _ = make_agent(tmp_path, plan)
    output = MissionOutput(Phase.PATROL, objective=object())  # type: ignore[arg-type]
    agent.granted = agent.ever_granted = True
    agent._watch_control(10.0, FlightMode.HOLD, True, output)
    assert agent._requests.qsize() == 1 and not agent.granted and not agent.overridden
    # bounded: at most max_control_retakes tries in the window, 3 s apart
    agent._busy.clear()
    for t_s in (10.5, 14.0, 18.0, 22.0, 26.0):
        agent._watch_control(t_s, FlightMode.HOLD, True, output)
        agent._busy.clear()
    assert agent.counters.control_retakes == agent.config.max_control_retakes
    # a pilot's mode change is a takeover: never fought
    agent2, _ = make_agent(tmp_path / "b", plan)
    agent2.granted = agent2.ever_granted = True
    agent2._watch_control(10.0, FlightMode.POSITION, True, output)
    agent2._watch_control(20.0, FlightMode.POSITION, True, output)
    assert agent2.overridden and agent2._requests.qsize() == 0
    agent.log.close()
    agent2.log.close()
