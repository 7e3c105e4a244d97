"""Synthetic plans for the distribution tests (no planner run: fast and exact)."""

from __future__ import annotations

from swarmcore.plan import (
    DronePlan,
    MissionParameters,
    Origin,
    Plan,
    PolygonENU,
    Trajectory,
)


def make_plan(
    drones: int = 2, knots: int = 8, mission: str = "dtest", altitude_m: float = 20.0
) -> Plan:
    """`drones` drones side by side, 200 m x 100 m each, a lawnmower of `knots` knots each."""
    entries = {}
    for sysid in range(1, drones + 1):
        x0 = (sysid - 1) * 200.0
        ring = [(x0, 0.0), (x0 + 200.0, 0.0), (x0 + 200.0, 100.0), (x0, 100.0)]
        trajectory = [
            (float(i) * 50.0, x0 + (i % 2) * 200.0, (i // 2) * 10.0 % 100.0, altitude_m,
             0.0, 0.0)
            for i in range(knots)
        ]
        entries[sysid] = DronePlan(
            sysid=sysid,
            region=[PolygonENU(exterior=ring)],
            altitude_band_m=(altitude_m - 2.0, altitude_m + 2.0),
            start_m=(x0 + 100.0, -15.0),
            trajectory=Trajectory(knots=trajectory),
        )
    return Plan(
        mission_id=mission,
        origin=Origin(lat_deg=42.6285498, lon_deg=13.2863428),
        parameters=MissionParameters(swath_m=40.0, lane_spacing_m=32.0, altitude_m=altitude_m),
        drones=entries,
    )
