"""NSB tasks, the null-space composer, the supervisor and the limits: pure functions, no I/O.

Use:
    from companion.control import Controller, Snapshot, OwnState, Objective, Reference
    ctl = Controller()
    out = ctl.step(Snapshot(t_s, drone_id, OwnState(x, y, z, yaw, vx, vy, vz),
                            Objective.track(Reference(wx, wy, wz, wvx, wvy, wvz)), neighbours))
    out.command  # companion.motion.VelocityEnu, within snapshot.envelope, always finite
See docs/controller.md.
"""

from companion.control.controller import Controller, ControllerState, control_step
from companion.control.errors import ControlConfigError
from companion.control.fence import Geofence, PolygonArea
from companion.control.formation import (
    CameraView,
    RingViewReport,
    default_ring_radius_m,
    ring_views_clear,
)
from companion.control.params import Composition, ControllerParams
from companion.control.references import orbit_reference
from companion.control.safety import pair_separation_bound_m
from companion.control.types import (
    ControlMode,
    ControlOutput,
    Diagnostics,
    Neighbour,
    Objective,
    OwnState,
    Reference,
    RingSpec,
    Snapshot,
    Target,
    TaskReport,
)

__all__ = [
    "CameraView",
    "Composition",
    "ControlConfigError",
    "ControlMode",
    "ControlOutput",
    "Controller",
    "ControllerParams",
    "ControllerState",
    "Diagnostics",
    "Geofence",
    "Neighbour",
    "Objective",
    "OwnState",
    "PolygonArea",
    "Reference",
    "RingSpec",
    "RingViewReport",
    "Snapshot",
    "Target",
    "TaskReport",
    "control_step",
    "default_ring_radius_m",
    "orbit_reference",
    "pair_separation_bound_m",
    "ring_views_clear",
]
