"""The mission state machine and its behaviours.

`step(state, inputs, config) -> (state, output)` is the whole mission logic, pure and
time-injected; `companion.mission.types` holds its data. docs/mission.md describes it.
"""

from companion.mission.machine import restored, ring_held, step
from companion.mission.types import (
    Action,
    Candidate,
    Identification,
    Inspection,
    LogEvent,
    MissionConfig,
    MissionInputs,
    MissionOutput,
    MissionState,
    PatrolClock,
    PatrolTrajectory,
    PublishAlert,
    RequestVehicle,
    TargetRecord,
    TargetStatus,
    TeammateLostPolicy,
    VehicleRequest,
    VehicleStatus,
)

__all__ = [
    "Action",
    "Candidate",
    "Identification",
    "Inspection",
    "LogEvent",
    "MissionConfig",
    "MissionInputs",
    "MissionOutput",
    "MissionState",
    "PatrolClock",
    "PatrolTrajectory",
    "PublishAlert",
    "RequestVehicle",
    "TargetRecord",
    "TargetStatus",
    "TeammateLostPolicy",
    "VehicleRequest",
    "VehicleStatus",
    "restored",
    "ring_held",
    "step",
]
