"""The paper's scenario in simulated time: three drones, the target in drone 1's region.

The mission state machine of each drone, the camera model aimed as the machine says, the
simulated detector (seeded, with noise and false positives), and an idealised vehicle that
follows the objective's reference (the NSB controller is tested elsewhere). Alerts and states
go from drone to drone one tick later, as over the bus.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import pytest

from companion.control.types import ControlMode, Objective, OwnState
from companion.mission import (
    MissionConfig,
    MissionInputs,
    MissionOutput,
    MissionState,
    PublishAlert,
    RequestVehicle,
    VehicleRequest,
    VehicleStatus,
    step,
)
from companion.perception import (
    CameraFrame,
    CameraModel,
    DetectionScenario,
    SimulatedDetector,
    pointing_along_travel,
    pointing_at,
)
from swarmcore.plan import Trajectory
from swarmcore.wire import AlertKind, DroneState, Phase, TargetAlert
from tests.support.states import drone_state

DT_S = 0.1
ALT_M = 20.0
TRUTH = (26.4166, 72.2725)  # the paper's target
SPEED_M_S = 5.0


def lanes(x_lanes: list[float], y_max: float) -> Trajectory:
    """North-south lanes at 5 m/s, 20 m up, turning on the spot at the ends."""
    knots = []
    t = 0.0
    y0, y1 = 0.0, y_max
    for i, x in enumerate(x_lanes):
        yaw = math.pi / 2.0 if i % 2 == 0 else -math.pi / 2.0
        if knots:
            t += math.dist(knots[-1][1:3], (x, y0)) / SPEED_M_S
        knots.append((t, x, y0, ALT_M, yaw, SPEED_M_S))
        t += abs(y1 - y0) / SPEED_M_S
        knots.append((t, x, y1, ALT_M, yaw, SPEED_M_S))
        y0, y1 = y1, y0
    return Trajectory(knots=knots)


@dataclass
class SimDrone:
    drone_id: int
    patrol: Trajectory
    config: MissionConfig
    detector: SimulatedDetector
    x: float
    y: float
    z: float = 0.0
    yaw: float = math.pi / 2.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    airborne: bool = False
    landing: bool = False
    state: MissionState = field(default_factory=MissionState)
    out: MissionOutput | None = None
    phases: list[Phase] = field(default_factory=list)
    alerts: list[TargetAlert] = field(default_factory=list)

    def own(self) -> OwnState:
        return OwnState(self.x, self.y, self.z, self.yaw, self.vx, self.vy, self.vz)

    def wire_state(self) -> DroneState:
        return drone_state(
            self.drone_id, self.x, self.y, self.z, phase=self.state.phase,
            target=self.out.target_id if self.out else None,
            yaw_rad=self.yaw, vx_m_s=self.vx, vy_m_s=self.vy, vz_m_s=self.vz,
        )

    def frame(self, t_s: float, camera: CameraModel) -> CameraFrame:
        position = (self.x, self.y, self.z)
        target = self.out.camera_target if self.out else None
        if target is not None:
            pointing = pointing_at(position, target)
        else:
            pointing = pointing_along_travel(camera, self.yaw, self.vx, self.vy)
        return CameraFrame(t_s, position, pointing, camera)

    def fly(self, objective: Objective | None, peers: dict[int, DroneState]) -> None:
        """An idealised vehicle: velocity = feed-forward + 1/s x position error, 8 m/s at most."""
        if self.landing or objective is None:
            self.vx = self.vy = 0.0
            self.vz = -2.0 if self.landing and self.z > 0.0 else 0.0
        else:
            goal, feed = self._goal(objective, peers)
            ex, ey, ez = (goal[i] - p for i, p in enumerate((self.x, self.y, self.z)))
            gain = 1.0 if objective.mode is not ControlMode.GOTO else 2.0
            vx, vy, vz = feed[0] + gain * ex, feed[1] + gain * ey, gain * ez
            cap = SPEED_M_S if objective.mode is ControlMode.GOTO else 8.0
            scale = min(1.0, cap / max(1e-9, math.hypot(vx, vy, vz)))
            self.vx, self.vy, self.vz = vx * scale, vy * scale, vz * scale
        self.x += self.vx * DT_S
        self.y += self.vy * DT_S
        self.z = max(0.0, self.z + self.vz * DT_S)
        if math.hypot(self.vx, self.vy) > 0.5:
            self.yaw = math.atan2(self.vy, self.vx)
        if self.z > 0.5:
            self.airborne = True
        if self.landing and self.z == 0.0:
            self.airborne = False

    def _goal(
        self, objective: Objective, peers: dict[int, DroneState]
    ) -> tuple[tuple[float, float, float], tuple[float, float]]:
        if objective.mode is ControlMode.RING:
            assert objective.target is not None and objective.ring is not None
            c, ring = objective.target, objective.ring
            mine = math.atan2(self.y - c.y_m, self.x - c.x_m)
            others = sorted(
                (math.atan2(p.y_m - c.y_m, p.x_m - c.x_m) - mine) % (2 * math.pi)
                for i, p in peers.items()
                if ring.member_ids and i in ring.member_ids
            )
            shift = 0.0
            if others:  # cyclic pursuit on the bearing gaps
                ahead, behind = others[0], 2 * math.pi - others[-1]
                shift = 0.5 * (ahead - behind) * 0.5
            b = mine + shift
            return (
                c.x_m + ring.radius_m * math.cos(b),
                c.y_m + ring.radius_m * math.sin(b),
                ring.altitude_m,
            ), (0.0, 0.0)
        ref = objective.reference
        assert ref is not None
        return (ref.x_m, ref.y_m, ref.z_m), (ref.vx_m_s, ref.vy_m_s)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_paper_scenario_detect_inspect_ring_identify_return_land(seed: int) -> None:
    camera = CameraModel()
    scenario = DetectionScenario(
        seed=seed,
        targets=[{"name": "survivor", "x_m": TRUTH[0], "y_m": TRUTH[1]}],  # type: ignore[list-item]
        position_noise_m=1.0,
        false_positive_rate=0.002,
    )
    region_lanes = {1: [20.0, 60.0, 100.0], 2: [140.0, 180.0, 220.0], 3: [260.0, 300.0, 340.0]}
    drones = {
        i: SimDrone(
            i,
            lanes(xs, 300.0),
            MissionConfig(drone_id=i, camera=camera, recruit_distance_m=400.0),
            SimulatedDetector(scenario, seed=seed * 100 + i),
            x=xs[0],
            y=-10.0,
        )
        for i, xs in region_lanes.items()
    }
    inbox: dict[int, list[TargetAlert]] = {i: [] for i in drones}
    ring_snapshot: dict[int, tuple[float, float]] = {}
    t_s = 0.0
    for _ in range(int(600.0 / DT_S)):
        t_s += DT_S
        states = {i: d.wire_state() for i, d in drones.items()}
        for i, d in drones.items():
            inputs = MissionInputs(
                t_s=t_s,
                own=d.own(),
                battery_frac=0.9,
                vehicle=VehicleStatus(link_ok=True, ready=True, airborne=d.airborne),
                patrol=d.patrol,
                peers={j: s for j, s in states.items() if j != i},
                detections=tuple(d.detector.detect(d.frame(t_s, camera))),
                alerts=tuple(inbox[i]),
            )
            inbox[i] = []
            d.state, d.out = step(d.state, inputs, d.config)
            if not d.phases or d.phases[-1] is not d.state.phase:
                d.phases.append(d.state.phase)
            for action in d.out.actions:
                if isinstance(action, PublishAlert):
                    d.alerts.append(action.alert)
                    for j in drones:
                        if j != i:
                            inbox[j].append(action.alert)
                    if action.alert.kind is AlertKind.IDENTIFIED:
                        ring_snapshot = {j: (o.x, o.y) for j, o in drones.items()}
                elif isinstance(action, RequestVehicle) and action.request is VehicleRequest.LAND:
                    d.landing = True
        for i, d in drones.items():
            d.fly(d.out.objective if d.out else None, {j: s for j, s in states.items() if j != i})
        if all(d.state.phase is Phase.LANDED for d in drones.values()):
            break

    one, two, three = drones[1], drones[2], drones[3]
    assert all(d.state.phase is Phase.LANDED for d in drones.values()), [
        d.phases for d in drones.values()
    ]
    # drone 1 found it, inspected it, rang it, went back to its patrol, came home
    assert one.phases[:5] == [
        Phase.TAKEOFF,
        Phase.PATROL,
        Phase.INSPECT,
        Phase.IDENTIFY,
        Phase.PATROL,
    ]
    assert one.phases[-3:] == [Phase.RETURN, Phase.LAND, Phase.LANDED]
    # the others were recruited onto the ring and resumed their patrols
    for d in (two, three):
        assert Phase.IDENTIFY in d.phases and Phase.INSPECT not in d.phases
        assert d.phases[d.phases.index(Phase.IDENTIFY) + 1] is Phase.PATROL
    identified = [a for d in drones.values() for a in d.alerts if a.kind is AlertKind.IDENTIFIED]
    assert len(identified) == 1 and identified[0].sender == 1
    assert math.dist((identified[0].x_m, identified[0].y_m), TRUTH) < 1.5
    confirmed = [a for a in one.alerts if a.kind is AlertKind.CONFIRMED]
    radius = confirmed[0].ring_radius_m
    assert radius is not None
    # at identification all three were on the ring, spread around the target
    bearings = sorted(math.atan2(y - TRUTH[1], x - TRUTH[0]) for x, y in ring_snapshot.values())
    gaps = [b - a for a, b in itertools.pairwise(bearings)]
    gaps.append(2 * math.pi - (bearings[-1] - bearings[0]))
    assert all(abs(g - 2 * math.pi / 3) < math.radians(20.0) for g in gaps)
    for x, y in ring_snapshot.values():
        assert abs(math.dist((x, y), TRUTH) - radius) < 3.0
    # everyone is home
    for d in drones.values():
        assert d.state.home is not None
        assert math.dist((d.x, d.y), d.state.home[:2]) < 3.0
