"""Wire messages as drones send them, for tests: one factory each, every field but the ones a test
cares about at a plain default (at rest, 20 m up, in patrol).

    drone_state(2, 10.0, 5.0, phase=Phase.INSPECT, target="T001-0001", battery=0.5)
    drone_state(2, seq=7, yaw_rad=0.3)              # any other DroneState field by its name
    target_alert(3, AlertKind.SUSPECTED, x_m=1.0, y_m=2.0, confidence=0.5)

A field given by its wire name in `fields` wins over the short argument (`battery_frac=` over
`battery=`), so a test can build invalid or edge-case states the same way.
"""

from __future__ import annotations

from swarmcore.wire import AlertKind, DroneState, Phase, TargetAlert, make_target_id


def drone_state(
    sender: int,
    x_m: float = 0.0,
    y_m: float = 0.0,
    z_m: float = 20.0,
    *,
    phase: Phase = Phase.PATROL,
    battery: float = 0.9,
    target: str | None = None,
    t_s: float = 0.0,
    **fields: object,
) -> DroneState:
    """Drone `sender`'s state at (x, y, z) in the mission frame, at rest and facing east."""
    values: dict[str, object] = dict(
        sender=sender, t_s=t_s, x_m=x_m, y_m=y_m, z_m=z_m, yaw_rad=0.0,
        vx_m_s=0.0, vy_m_s=0.0, vz_m_s=0.0, phase=phase, battery_frac=battery, target_id=target,
    )
    values.update(fields)
    return DroneState.model_validate(values)


def target_alert(
    sender: int,
    kind: AlertKind = AlertKind.CONFIRMED,
    target_id: str | None = None,
    x_m: float = 26.4,
    y_m: float = 72.3,
    *,
    confidence: float = 0.9,
    detector: int | None = None,
    t_s: float = 0.0,
    **fields: object,
) -> TargetAlert:
    """Drone `sender`'s alert about a target at (x, y) that `detector` (default: the sender)
    found first; the target's id defaults to the detector's first."""
    found_by = sender if detector is None else detector
    values: dict[str, object] = dict(
        sender=sender, t_s=t_s, kind=kind,
        target_id=make_target_id(found_by, 1) if target_id is None else target_id,
        x_m=x_m, y_m=y_m, confidence=confidence, detector=found_by,
    )
    values.update(fields)
    return TargetAlert.model_validate(values)
