"""The simulated mission's scenario: the paper's layout, targets, faults, and the settings a run
is made of (`SimulationSpec`); pure data, parsed from the command line by `simulate`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from groundstation.planning.energy import DEFAULT_PROFILE
from swarmcore.errors import ConfigError
from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.plan import VehicleProfile

PAPER_ORIGIN = GeoPoint(42.6285498, 13.2863428, 0.0)
PAPER_GROUND_ALT_M = 950.0
"""The paper's area lies about 950 m above mean sea level: the simulated homes are put there, so
that the companions meet heights as a real site reports them (GLOBAL_POSITION_INT.alt and
HOME_POSITION above sea level, relative_alt above home)."""
DEFAULT_LAUNCH_DISTANCE_M = 15.0
VEHICLE_PARAMS: dict[str, dict[str, float]] = {
    # What deploy/px4-params.txt and deploy/ardupilot-params.parm set on a real drone, for the
    # stub vehicles to fly with the same failsafe choices (tests/unit/test_deploy_files.py).
    # The pack comes from the vehicle profile (SimulationSpec.vehicle: --battery-mah).
    "px4": {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5},
    "ardupilot": {"GUID_TIMEOUT": 3},
}
SIM_VEHICLE = DEFAULT_PROFILE.model_copy(update={"name": "quad-10ah", "capacity_mah": 10000.0})
"""The simulated drones: the stub's default quad (ArduCopter SITL's, whose 3300 mAh pack lasts
about 7 minutes) with a 10 Ah pack (`deploy/vehicles/quad-10ah.yaml`): the paper's mission with a
target found does not fit the 3300 mAh pack (`groundstation plan` says so), it fits this one."""
PAPER_TARGET_M = (26.4166, 72.2725)
REGION_W_M, REGION_H_M = 200.0, 100.0


FAULT_KINDS = ("kill-companion", "kill-stub", "stall-companion", "garbage")
STALL_WALL_S = 1.5


@dataclass(frozen=True)
class Fault:
    """`kind:drone@t_s`: kill-companion, kill-stub, stall-companion (SIGSTOP for `stall_s` of
    wall time, then SIGCONT: the controller's output goes stale); or `garbage@t_s` (a burst of
    malformed zenoh messages)."""

    kind: str
    at_s: float
    drone: int | None = None

    @classmethod
    def parse(cls, text: str) -> Fault:
        head, sep, at = text.partition("@")
        kind, _, drone = head.partition(":")
        try:
            at_s = float(at) if sep else math.nan
            drone_id = int(drone) if drone else None
        except ValueError:
            raise ConfigError(f"bad fault {text!r}: expected KIND[:DRONE]@SECONDS") from None
        if kind not in FAULT_KINDS or not math.isfinite(at_s):
            raise ConfigError(
                f"bad fault {text!r}: kill-companion:N@T, kill-stub:N@T, stall-companion:N@T, "
                "garbage@T"
            )
        if kind != "garbage" and drone_id is None:
            raise ConfigError(f"bad fault {text!r}: which drone? (e.g. {kind}:2@60)")
        return cls(kind, at_s, drone_id)

    def label(self) -> str:
        who = f":{self.drone}" if self.drone is not None else ""
        return f"{self.kind}{who}@{self.at_s:g}"


@dataclass
class SimulationSpec:
    name: str = "paper"
    drones: int = 3
    area: Path | None = None  # None: the paper's layout, 200 m x 100 m per drone
    targets: list[tuple[float, float]] = field(default_factory=lambda: [PAPER_TARGET_M])
    decoys: list[tuple[float, float]] = field(default_factory=list)  # transient look-alikes
    false_positive_rate: float = 0.0
    recruit_distance_m: float = 1000.0
    autopilot: str = "px4"  # px4, ardupilot or mixed (odd drones PX4, even ArduPilot)
    speedup: float = 5.0
    faults: list[Fault] = field(default_factory=list)
    timeout_s: float = 900.0  # wall seconds
    seed: int = 1
    identify_hold_s: float | None = None
    topology: str = "mesh"  # mesh: every companion connects to every other; router: via this
    ground_alt_m: float | None = PAPER_GROUND_ALT_M  # the plan's ground (None: the planner's)
    launch_distance_m: float = DEFAULT_LAUNCH_DISTANCE_M  # paper layout: launch points south
    home_alt_offsets_m: list[float] = field(default_factory=list)  # per drone, above the ground
    vehicle: VehicleProfile = SIM_VEHICLE  # the plan's energy figures and the stubs' pack
    secure: bool = False  # TLS, access control, MAVLink signing (groundstation.secure_sim)
    extra_companion_args: list[str] = field(default_factory=list)


def paper_area_geojson(
    drones: int, origin: GeoPoint = PAPER_ORIGIN, launch_distance_m: float = 15.0
) -> dict[str, Any]:
    """The paper's area: one 200 m x 100 m sub-region per drone, in rows of at most three, each
    drone launched `launch_distance_m` south of the area's southern edge."""
    cols = min(drones, 3)
    rows = math.ceil(drones / 3)
    width_m, height_m = cols * REGION_W_M, rows * REGION_H_M
    plane = LocalTangentPlane(origin)
    ring = []
    for x_m, y_m in ((0, 0), (width_m, 0), (width_m, height_m), (0, height_m), (0, 0)):
        p = plane.to_geodetic(x_m, y_m, 0.0)
        ring.append([round(p.lon_deg, 8), round(p.lat_deg, 8)])
    starts = []
    for i in range(drones):
        x_m = (i + 0.5) * width_m / drones
        p = plane.to_geodetic(x_m, -launch_distance_m, 0.0)
        starts.append(
            {
                "type": "Feature",
                "properties": {"drone": i + 1},
                "geometry": {
                    "type": "Point",
                    "coordinates": [round(p.lon_deg, 8), round(p.lat_deg, 8)],
                },
            }
        )
    return {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": f"paper area, {drones} sub-regions"},
                "geometry": {"type": "Polygon", "coordinates": [ring]},
            },
            *starts,
        ],
    }


def points(text: str | None, default: list[tuple[float, float]]) -> list[tuple[float, float]]:
    if text is None:
        return default
    if text.strip().lower() == "none":
        return []
    targets = []
    for part in text.split(";"):
        try:
            x_text, y_text = part.split(",")
            targets.append((float(x_text), float(y_text)))
        except ValueError:
            raise ConfigError(f"bad point list {text!r}: expected 'X,Y;X,Y' or none") from None
    return targets


def numbers(text: str | None) -> list[float]:
    if text is None:
        return []
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise ConfigError(f"bad number list {text!r}: expected 'DZ,DZ,...'") from None
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"bad number list {text!r}: finite numbers only")
    return values
