"""The MAVLink adapter: telemetry in, commands, the setpoint streamer.

    from companion.vehicle import VehicleAdapter, VehicleConfig, VelocityEnu

See `companion.vehicle.adapter` for a usage example and docs/vehicle.md for the rules it follows.
"""

from companion.motion import VelocityEnu, VelocityEnvelope
from companion.vehicle.adapter import (
    NotConfirmed,
    StateTimeout,
    VehicleAdapter,
    VehicleConfig,
    VehicleNotReady,
)
from companion.vehicle.autopilot import Autopilot, FlightMode
from companion.vehicle.commands import CommandAck, CommandClient, CommandPolicy
from companion.vehicle.linkwatch import LinkState
from companion.vehicle.setpoints import SetpointStreamer
from companion.vehicle.telemetry import LandedState, Readiness, VehicleState
from companion.vehicle.tlog import TlogWriter
from companion.vehicle.vclock import VehicleClock

__all__ = [
    "Autopilot",
    "CommandAck",
    "CommandClient",
    "CommandPolicy",
    "FlightMode",
    "LandedState",
    "LinkState",
    "NotConfirmed",
    "Readiness",
    "SetpointStreamer",
    "StateTimeout",
    "TlogWriter",
    "VehicleAdapter",
    "VehicleClock",
    "VehicleConfig",
    "VehicleNotReady",
    "VehicleState",
    "VelocityEnu",
    "VelocityEnvelope",
]
