"""The detector interface, and a simulated detector driven by a scenario.

A detector looks at one camera frame and reports detections as ground positions in the mission
ENU frame. The simulated one knows where the scenario's targets are and what the camera sees
(`camera.in_view`); a real one (a neural network on the image) plugs in behind the same
`Detector` protocol, projecting its image boxes with `camera.ground_point_of_ray`.

Scenario file (YAML), every field optional except `targets`:

    seed: 7
    targets:
      - {name: survivor-1, x_m: 26.4166, y_m: 72.2725}
    p_detect_max: 0.95            # probability per frame up to `full_range_m`
    full_range_m: 40.0
    p_detect_at_range: 0.3        # falls linearly to this at the camera's range, 0 beyond
    position_noise_m: 1.0         # standard deviation of the reported x and y, m
    false_positive_rate: 0.01     # probability per frame of a spurious detection in the footprint
    decoys:                       # look-alikes seen only for a while (a shadow, an animal
      - {name: shadow, x_m: 120.0, y_m: 30.0, max_detections: 12}   # that moves off): the
                                  # orbit of Phase 2 then fails to confirm them
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry import Point

from companion.perception.camera import CameraModel, CameraPointing, Vec3, footprint, in_view
from swarmcore.yamlfile import read_mapping, validated


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One camera frame: when, from where, looking where. `image` is for real detectors."""

    t_s: float
    position: Vec3
    pointing: CameraPointing
    camera: CameraModel
    image: Any = None


@dataclass(frozen=True, slots=True)
class Detection:
    """Something that looks like a person at (x, y, z) in the mission frame."""

    x_m: float
    y_m: float
    z_m: float
    confidence: float
    t_s: float


class Detector(Protocol):
    def detect(self, frame: CameraFrame) -> list[Detection]:
        """The detections in `frame` (empty when nothing is seen)."""
        ...


class ScenarioTarget(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: str
    x_m: float
    y_m: float
    z_m: float = 0.0


class ScenarioDecoy(ScenarioTarget):
    """Something that looks like a person for its first `max_detections` detections only."""

    max_detections: int = Field(default=12, ge=1)


class DetectionScenario(BaseModel):
    """Ground truth and sensor behaviour for the simulated detector."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    seed: int = 0
    targets: list[ScenarioTarget]
    decoys: list[ScenarioDecoy] = Field(default_factory=list)
    p_detect_max: float = Field(default=0.95, ge=0.0, le=1.0)
    full_range_m: float = Field(default=40.0, gt=0.0)
    p_detect_at_range: float = Field(default=0.3, ge=0.0, le=1.0)
    position_noise_m: float = Field(default=1.0, ge=0.0)
    false_positive_rate: float = Field(default=0.01, ge=0.0, le=1.0)
    false_positive_confidence: float = Field(default=0.5, ge=0.0, le=1.0)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DetectionScenario:
        return validated(cls, data, "detection scenario")

    @classmethod
    def from_file(cls, path: str | Path) -> DetectionScenario:
        return cls.from_dict(read_mapping(path, "detection scenario"))

    def detection_probability(self, distance_m: float, range_m: float) -> float:
        """Per-frame probability of detecting a target in view at `distance_m`."""
        if distance_m > range_m:
            return 0.0
        if distance_m <= self.full_range_m or range_m <= self.full_range_m:
            return self.p_detect_max
        s = (distance_m - self.full_range_m) / (range_m - self.full_range_m)
        return self.p_detect_max + s * (self.p_detect_at_range - self.p_detect_max)


class SimulatedDetector:
    """Detections drawn from a scenario; the same seed gives the same detections."""

    def __init__(self, scenario: DetectionScenario, seed: int | None = None) -> None:
        self.scenario = scenario
        self._rng = random.Random(scenario.seed if seed is None else seed)
        self._decoy_detections = [0] * len(scenario.decoys)

    def detect(self, frame: CameraFrame) -> list[Detection]:
        s = self.scenario
        detections: list[Detection] = []
        for index, target in enumerate([*s.targets, *s.decoys]):
            point = (target.x_m, target.y_m, target.z_m)
            if not in_view(frame.camera, frame.position, frame.pointing, point):
                continue
            decoy = index - len(s.targets)  # >= 0 for a decoy
            if decoy >= 0 and self._decoy_detections[decoy] >= s.decoys[decoy].max_detections:
                continue
            p = s.detection_probability(math.dist(frame.position, point), frame.camera.range_m)
            if self._rng.random() < p:
                if decoy >= 0:
                    self._decoy_detections[decoy] += 1
                detections.append(
                    Detection(
                        target.x_m + self._rng.gauss(0.0, s.position_noise_m),
                        target.y_m + self._rng.gauss(0.0, s.position_noise_m),
                        target.z_m,
                        confidence=p,
                        t_s=frame.t_s,
                    )
                )
        if s.false_positive_rate > 0.0 and self._rng.random() < s.false_positive_rate:
            spurious = self._random_ground_point(frame)
            if spurious is not None:
                detections.append(
                    Detection(*spurious, confidence=s.false_positive_confidence, t_s=frame.t_s)
                )
        return detections

    def _random_ground_point(self, frame: CameraFrame) -> Vec3 | None:
        area = footprint(frame.camera, frame.position, frame.pointing)
        if area.is_empty:
            return None
        min_x, min_y, max_x, max_y = area.bounds
        for _ in range(64):  # rejection sampling; a convex footprint fills most of its box
            x, y = self._rng.uniform(min_x, max_x), self._rng.uniform(min_y, max_y)
            if area.contains(Point(x, y)):
                return (x, y, 0.0)
        return None
