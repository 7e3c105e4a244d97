"""Camera model and detectors (simulated, or a real one behind the same interface)."""

from companion.perception.camera import (
    CameraModel,
    CameraPointing,
    footprint,
    footprint_length_m,
    ground_point_of_ray,
    in_view,
    max_confirmation_speed_m_s,
    pointing_along_travel,
    pointing_at,
    teammates_in_view,
)
from companion.perception.detector import (
    CameraFrame,
    Detection,
    DetectionScenario,
    Detector,
    ScenarioTarget,
    SimulatedDetector,
)

__all__ = [
    "CameraFrame",
    "CameraModel",
    "CameraPointing",
    "Detection",
    "DetectionScenario",
    "Detector",
    "ScenarioTarget",
    "SimulatedDetector",
    "footprint",
    "footprint_length_m",
    "ground_point_of_ray",
    "in_view",
    "max_confirmation_speed_m_s",
    "pointing_along_travel",
    "pointing_at",
    "teammates_in_view",
]
