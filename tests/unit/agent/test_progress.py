"""The patrol's progress: the file (companion.progress), the tick's drain and progress, the
restart in the waiting state, and the progress on the wire."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from companion.config import AgentConfig
from companion.progress import (
    PROGRESS_EVERY_S,
    Progress,
    ProgressStatus,
    progress_path,
    read_progress,
    write_progress,
)
from companion.tick import Ticker, TickInputs
from companion.vehicle.autopilot import FlightMode
from companion.vehicle.telemetry import VehicleState
from swarmcore.errors import ConfigError
from swarmcore.plan import Plan, drone_digest
from swarmcore.wire import CommandKind, DroneState, MissionCommand, Phase
from tests.support.plans import make_plan
from tests.support.vehicle import moved, vehicle_state


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> Plan:
    return make_plan(tmp_path_factory.mktemp("progress"))


def progress(plan: Plan, status: ProgressStatus = ProgressStatus.AWAIT_SWAP,
             tau_s: float = 42.5) -> Progress:
    return Progress(plan.mission_id, drone_digest(plan, 1), 1, status, tau_s,
                    plan.drone(1).trajectory.end_time_s, wall_s=1.0)


def ticker(plan: Plan, **config: object) -> Ticker:
    return Ticker(plan, AgentConfig(sysid=1, link="udpin:127.0.0.1:14540", **config))  # type: ignore[arg-type]


def on_pad(plan: Plan, **kw: object) -> VehicleState:
    x, y = plan.drone(1).start_m
    return vehicle_state(x, y, 0.0, plan_ground_alt_m=plan.origin.alt_m, **kw)  # type: ignore[arg-type]


def step(t: Ticker, v: VehicleState, t_s: float, **kw: object) -> object:
    return t.step(TickInputs(t_s=t_s, vehicle=moved(v, t_s=t_s), link_ok=True, ready=True,
                             stream_gap_s=0.05, **kw))  # type: ignore[arg-type]


def test_the_file_round_trips_and_is_replaced_atomically(plan: Plan, tmp_path: Path) -> None:
    path = progress_path(tmp_path / "state", 1)
    assert read_progress(path) is None
    first = progress(plan, ProgressStatus.FLYING, 10.0)
    write_progress(path, first)
    write_progress(path, progress(plan))
    assert read_progress(path) == progress(plan)
    assert json.loads(path.read_text())["status"] == "await_swap"
    assert os.listdir(path.parent) == [path.name]  # no temp file left behind


def test_an_unreadable_file_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "progress_drone1.json"
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="unreadable") as info:
        read_progress(path)
    assert "\n" not in str(info.value)


def test_written_on_a_new_status_or_every_few_seconds_of_tau(plan: Plan) -> None:
    last = progress(plan, ProgressStatus.FLYING, 10.0)
    assert progress(plan, ProgressStatus.FLYING, 10.0 + PROGRESS_EVERY_S).worth_writing(last)
    assert not progress(plan, ProgressStatus.FLYING, 11.0).worth_writing(last)
    assert progress(plan, ProgressStatus.AWAIT_SWAP, 10.0).worth_writing(last)


def test_the_tick_measures_the_drain_from_each_new_battery_reading(plan: Plan) -> None:
    t = ticker(plan, battery_capacity_mah=3300.0)
    v = on_pad(plan)
    for i in range(20):
        reading = moved(v, battery_current_a=28.0, battery_consumed_mah=0.0 + i,
                        battery_time_s=0.5 * i)
        step(t, reading, 0.5 * i)
    assert t.energy.current_a == pytest.approx(28.0)
    assert t.mission_config.reserve_frac == 0.2


def test_a_restart_with_this_flights_progress_waits_for_the_resume(plan: Plan) -> None:
    t = ticker(plan)
    assert t.restore(progress(plan))
    v = on_pad(plan, battery=1.0)
    for i in range(40):
        out = step(t, v, 0.1 * i)
        assert out.phase is Phase.AWAIT_SWAP and not out.take_control  # type: ignore[attr-defined]
    state = t.wire_state(moved(v, t_s=4.0), True, 4.0)
    assert isinstance(state, DroneState) and state.phase is Phase.AWAIT_SWAP
    assert state.patrol is not None and state.patrol.tau_s == pytest.approx(42.5)
    resume = MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RESUME)
    out = step(t, v, 5.0, commands=(resume,))
    assert out.phase is Phase.TAKEOFF and out.take_control  # type: ignore[attr-defined]
    t.took_control(True)
    out = step(t, moved(v, mode=FlightMode.OFFBOARD, armed=True), 5.1)
    assert out.command is not None  # type: ignore[attr-defined]


@pytest.mark.parametrize("which", ["finished", "other plan", "other drone"])
def test_a_finished_or_foreign_progress_is_not_restored(plan: Plan, which: str) -> None:
    p = progress(plan)
    if which == "finished":
        p = progress(plan, ProgressStatus.FINISHED)
    elif which == "other plan":
        p = Progress(p.mission_id, "0" * 64, 1, p.status, p.tau_s, p.end_s)
    else:
        p = Progress(p.mission_id, p.digest, 2, p.status, p.tau_s, p.end_s)
    t = ticker(plan)
    assert not t.restore(p)
    assert t.mission.phase is Phase.WAIT


def test_no_progress_before_the_patrol_has_begun(plan: Plan) -> None:
    t = ticker(plan)
    step(t, on_pad(plan), 0.0)
    assert t.mission.phase is Phase.TAKEOFF and t.progress() is None


def test_the_agent_restores_this_flights_progress_from_its_state_dir(
    plan: Plan, tmp_path: Path
) -> None:
    from companion.agent import Agent

    config = AgentConfig(sysid=1, link="udpin:127.0.0.1:14540", log_dir=tmp_path / "logs")
    write_progress(progress_path(tmp_path / "logs" / "state", 1), progress(plan, tau_s=30.0))
    agent = Agent(config, plan)
    try:
        assert agent.ticker.mission.phase is Phase.AWAIT_SWAP
        assert agent.ticker.mission.patrol_clock is not None
        assert agent.ticker.mission.patrol_clock.tau_paused_s == 30.0
    finally:
        agent.log.close()
    elsewhere = AgentConfig(sysid=1, link="udpin:127.0.0.1:14540", log_dir=tmp_path / "logs",
                            state_dir=tmp_path / "empty")
    fresh = Agent(elsewhere, plan)
    try:
        assert fresh.ticker.mission.phase is Phase.WAIT
    finally:
        fresh.log.close()
