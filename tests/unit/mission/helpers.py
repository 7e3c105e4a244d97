"""Building blocks for the mission state machine tests: a straight patrol, inputs, a runner."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from companion.control.types import OwnState
from companion.mission import (
    LogEvent,
    MissionConfig,
    MissionInputs,
    MissionOutput,
    MissionState,
    PublishAlert,
    RequestVehicle,
    VehicleStatus,
    step,
)
from companion.perception import Detection
from swarmcore.plan import Trajectory
from swarmcore.wire import AlertKind, Phase, TargetAlert
from tests.support.states import target_alert

ALT_M = 20.0
# 100 m east at 5 m/s, 20 m up, then 100 m back west: 40 s of patrol
PATROL = Trajectory(
    knots=[
        (0.0, 0.0, 0.0, ALT_M, 0.0, 5.0),
        (20.0, 100.0, 0.0, ALT_M, 0.0, 5.0),
        (21.0, 100.0, 0.0, ALT_M, math.pi, 0.0),
        (41.0, 0.0, 0.0, ALT_M, math.pi, 5.0),
    ]
)
AIRBORNE = VehicleStatus(link_ok=True, ready=True, airborne=True)
RAMP_S = MissionConfig(drone_id=1).rejoin_ramp_s
ON_GROUND = VehicleStatus(link_ok=True, ready=True, airborne=False)


def own(x: float = 0.0, y: float = 0.0, z: float = ALT_M, yaw: float = 0.0) -> OwnState:
    return OwnState(x, y, z, yaw)


def eased_s(elapsed_s: float, ramp_s: float = RAMP_S) -> float:
    """How far tau has run `elapsed_s` after the patrol clock starts again (its rate eased in
    over `ramp_s`, `PatrolClock`)."""
    if elapsed_s < ramp_s:
        return elapsed_s * elapsed_s / (2.0 * ramp_s)
    return elapsed_s - 0.5 * ramp_s


def seen(x: float, y: float, t_s: float = 0.0, confidence: float = 0.9) -> Detection:
    return Detection(x, y, 0.0, confidence, t_s)


def alert(
    kind: AlertKind,
    target_id: str,
    x: float,
    y: float,
    sender: int,
    detector: int | None = None,
    ring_radius_m: float | None = None,
) -> TargetAlert:
    return target_alert(sender, kind, target_id, x, y, detector=detector,
                        ring_radius_m=ring_radius_m)


@dataclass
class Runner:
    """Steps the machine, keeping state and everything it output."""

    config: MissionConfig
    state: MissionState = field(default_factory=MissionState)
    t_s: float = 0.0
    outputs: list[MissionOutput] = field(default_factory=list)

    def tick(self, dt_s: float = 0.1, **inputs: Any) -> MissionOutput:
        self.t_s += dt_s
        defaults: dict[str, Any] = {
            "own": own(),
            "battery_frac": 0.9,
            "vehicle": AIRBORNE,
            "patrol": PATROL,
        }
        defaults.update(inputs)
        self.state, out = step(self.state, MissionInputs(t_s=self.t_s, **defaults), self.config)
        self.outputs.append(out)
        return out

    @property
    def phase(self) -> Phase:
        return self.state.phase

    def alerts(self, kind: AlertKind | None = None) -> list[TargetAlert]:
        found = [a.alert for o in self.outputs for a in o.actions if isinstance(a, PublishAlert)]
        return [a for a in found if kind is None or a.kind is kind]

    def requests(self) -> list[str]:
        return [
            a.request.value
            for o in self.outputs
            for a in o.actions
            if isinstance(a, RequestVehicle)
        ]

    def events(self, kind: str) -> list[str]:
        return [
            a.detail
            for o in self.outputs
            for a in o.actions
            if isinstance(a, LogEvent) and a.kind == kind
        ]


def patrolling(config: MissionConfig, at_tau_s: float = 5.0) -> Runner:
    """A runner whose drone took off at the origin and patrols, w(tau) reached at `at_tau_s`."""
    runner = Runner(config)
    runner.tick(own=own(0.0, 0.0, 0.0), vehicle=ON_GROUND)
    assert runner.phase is Phase.TAKEOFF
    runner.tick(own=own(0.0, 0.0, ALT_M))
    assert runner.phase is Phase.PATROL
    runner.tick(own=own(0.0, 0.0, ALT_M))  # on w(0), at rest: the patrol clock starts
    clock = runner.state.patrol_clock
    assert clock is not None and clock.running
    while clock.tau_s(runner.t_s) < at_tau_s - 1e-9:  # on w(tau) (its rate eased in first)
        (x, y, z, _), _ = PATROL.sample(clock.tau_s(runner.t_s + 0.1))
        runner.tick(own=own(x, y, z))
    return runner


def with_phase(state: MissionState, phase: Phase) -> MissionState:
    return replace(state, phase=phase)
