"""The companion's tick as a plain object (companion.tick.Ticker): the vertical datum and the
launch check before anything is armed, who flies the vehicle, the command inside the envelope,
and no ghost pose on the bus. No event loop, no subprocess, no monkeypatching."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.config import AgentConfig
from companion.tick import Ticker, TickInputs, TickOutput
from companion.vehicle.autopilot import FlightMode
from companion.vehicle.telemetry import VehicleState
from swarmcore.plan import Plan
from swarmcore.wire import (
    CommandKind,
    ControlHolder,
    DroneState,
    DroneStatus,
    MissionCommand,
    Phase,
)
from tests.support.plans import SITE_GROUND_ALT_M, make_plan
from tests.support.vehicle import moved, vehicle_state

ALT_M = 20.0


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> Plan:
    return make_plan(tmp_path_factory.mktemp("tick"), launch_m=[(10.0, -300.0)])


def ticker(plan: Plan) -> Ticker:
    return Ticker(plan, AgentConfig(sysid=1, link="udpin:127.0.0.1:14540"))


def step(t: Ticker, v: VehicleState, t_s: float, **kw: object) -> TickOutput:
    return t.step(TickInputs(t_s=t_s, vehicle=moved(v, t_s=t_s), link_ok=True, ready=True,
                             stream_gap_s=kw.pop("gap_s", 0.05), **kw))  # type: ignore[arg-type]


def on_launch_pad(plan: Plan, home_alt_m: float = SITE_GROUND_ALT_M, **kw: object) -> VehicleState:
    x, y = plan.drone(1).start_m
    return vehicle_state(x, y, 0.0, home_alt_m=home_alt_m,
                         plan_ground_alt_m=plan.origin.alt_m, **kw)  # type: ignore[arg-type]


def take_off(plan: Plan, home_alt_m: float = SITE_GROUND_ALT_M) -> tuple[Ticker, VehicleState]:
    t = ticker(plan)
    v = on_launch_pad(plan, home_alt_m)
    out = step(t, v, 0.0)
    assert out.refused is None and out.phase is Phase.TAKEOFF and out.take_control
    t.took_control(True)
    return t, v


def test_the_patrol_height_is_above_the_drones_own_launch_point(plan: Plan) -> None:
    """A home 15 m above the plan's ground: the drone climbs to 15 + 20 m in the mission frame
    (20 m above its own ground), and its fence's altitude band moves with it."""
    t, v = take_off(plan, home_alt_m=SITE_GROUND_ALT_M + 15.0)
    assert t.flight is not None and t.flight.home_z_m == pytest.approx(15.0, abs=0.05)
    assert t.flight.fence.z_min_m == pytest.approx(plan.drone(1).altitude_band_m[0] + 15.0)
    out = step(t, moved(v, mode=FlightMode.OFFBOARD, armed=True), 0.1)
    assert out.command is not None and out.command.vz_m_s > 0.5  # climbing
    objective = t.last_output.objective if t.last_output else None
    assert objective is not None and objective.reference is not None
    assert objective.reference.z_m == pytest.approx(15.0 + ALT_M, abs=0.05)


@pytest.mark.parametrize(
    ("home_alt_m", "words"),
    [
        (488.0, "462.0 m below the plan's ground"),
        (SITE_GROUND_ALT_M + 40.0, "40.0 m above the plan's ground"),
    ],
)
def test_a_home_that_disagrees_with_the_plans_ground_is_refused(
    plan: Plan, home_alt_m: float, words: str
) -> None:
    t = ticker(plan)
    out = step(t, on_launch_pad(plan, home_alt_m), 0.0)
    assert out.refused is not None and words in out.refused and "\n" not in out.refused
    assert not out.take_control and out.command is None and t.flight is None


def test_a_home_outside_every_corridor_is_refused(plan: Plan) -> None:
    t = ticker(plan)
    v = vehicle_state(600.0, 400.0, 0.0, plan_ground_alt_m=plan.origin.alt_m)
    out = step(t, v, 0.0)
    assert out.refused is not None and "outside the area and its launch corridors" in out.refused
    assert not out.take_control


def test_a_home_whose_two_altitudes_disagree_is_refused(plan: Plan) -> None:
    v = on_launch_pad(plan)
    v = moved(v, relative_alt_m=-12.0)  # alt - relative_alt is 12 m off HOME_POSITION
    out = step(ticker(plan), v, 0.0)
    assert out.refused is not None and "disagree" in out.refused


def test_commands_flow_only_while_the_companion_holds_the_vehicle(plan: Plan) -> None:
    t, v = take_off(plan)
    offboard = moved(v, mode=FlightMode.OFFBOARD, armed=True)
    out = step(t, offboard, 0.1)
    assert out.holder is ControlHolder.COMPANION and out.command is not None
    assert t.config.envelope.contains(out.command)
    # A pilot switches to position mode: no command, reported, never taken back.
    pilot = moved(offboard, mode=FlightMode.POSITION)
    for i in range(200):
        out = step(t, pilot, 0.2 + 0.05 * i)
        assert out.command is None and not out.take_control
        assert out.holder is ControlHolder.PILOT
    # The operator resumes: the vehicle is asked for again.
    resume = MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RESUME)
    out = step(t, pilot, 30.0, commands=(resume,))
    assert out.take_control


def test_no_ghost_pose_once_it_is_older_than_a_second(plan: Plan) -> None:
    t, v = take_off(plan)
    fresh = t.wire_state(moved(v, t_s=5.0), True, 5.2)
    assert isinstance(fresh, DroneState) and fresh.pose_age_s == pytest.approx(0.2)
    stale = t.wire_state(moved(v, t_s=5.0), True, 6.1)
    assert isinstance(stale, DroneStatus) and stale.reason == "no fresh position"
    lost = t.wire_state(moved(v, t_s=5.0), False, 5.1)
    assert isinstance(lost, DroneStatus) and lost.phase is Phase.LINK_LOST


def test_a_non_finite_position_never_reaches_a_command(plan: Plan) -> None:
    t, v = take_off(plan)
    bad = moved(v, mode=FlightMode.OFFBOARD, armed=True, x_m=math.nan)
    out = step(t, bad, 0.1)
    assert out.command is None or out.command.is_finite()


def test_a_mission_without_a_home_waits(plan: Plan, tmp_path: Path) -> None:
    t = ticker(plan)
    v = moved(on_launch_pad(plan), home=None)
    out = step(t, v, 0.0)
    assert out.phase is Phase.WAIT and out.refused is None and not out.take_control


def test_the_plans_sorties_become_the_missions_breaks(plan: Plan) -> None:
    from swarmcore.plan import EnergyEstimate, Sortie

    traj = plan.drone(1).trajectory
    mid_s = (traj.start_time_s + traj.end_time_s) / 2.0
    estimate = EnergyEstimate(flight_time_s=100.0, charge_mah=1000.0, battery_share=0.3,
                              fits=True)
    sorties = [Sortie(patrol_from_s=traj.start_time_s, patrol_to_s=mid_s, energy=estimate),
               Sortie(patrol_from_s=mid_s, patrol_to_s=traj.end_time_s, energy=estimate)]
    split = plan.model_copy(update={"drones": {
        **plan.drones, 1: plan.drone(1).model_copy(update={"sorties": sorties})}})
    assert ticker(split).mission_config.sortie_ends_s == (mid_s,)  # the last one is the end
    assert ticker(plan).mission_config.sortie_ends_s == ()
