"""The simulated detector: sees only what the camera sees, falls off with range, is seeded."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from shapely.geometry import Point

from companion.perception import (
    CameraFrame,
    CameraModel,
    CameraPointing,
    DetectionScenario,
    Detector,
    SimulatedDetector,
    footprint,
)
from swarmcore.errors import ConfigError

NADIR = CameraPointing(0.0, -math.pi / 2.0)
CAM = CameraModel()


def frame(x: float, y: float, t_s: float = 0.0, z: float = 20.0) -> CameraFrame:
    return CameraFrame(t_s, (x, y, z), NADIR, CAM)


def scenario(**changes: object) -> DetectionScenario:
    data: dict[str, object] = {
        "seed": 3,
        "targets": [{"name": "a", "x_m": 26.4166, "y_m": 72.2725}],
        "false_positive_rate": 0.0,
    }
    data.update(changes)
    return DetectionScenario.from_dict(data)


def test_detects_a_target_in_view_with_the_scenario_noise() -> None:
    detector: Detector = SimulatedDetector(scenario(position_noise_m=1.0))
    detections = [d for i in range(400) for d in detector.detect(frame(26.0, 70.0, i * 0.1))]
    rate = len(detections) / 400
    assert rate == pytest.approx(0.95, abs=0.04)
    xs = [d.x_m for d in detections]
    mean_x = sum(xs) / len(xs)
    std_x = math.sqrt(sum((x - mean_x) ** 2 for x in xs) / len(xs))
    assert mean_x == pytest.approx(26.4166, abs=0.2)
    assert std_x == pytest.approx(1.0, abs=0.15)


def test_never_detects_what_is_out_of_view() -> None:
    detector = SimulatedDetector(scenario())
    assert all(not detector.detect(frame(26.0 + 25.0, 72.0, i * 0.1)) for i in range(200))


def test_probability_falls_off_with_range() -> None:
    s = scenario(full_range_m=30.0, p_detect_at_range=0.2)
    assert s.detection_probability(10.0, 80.0) == pytest.approx(0.95)
    assert s.detection_probability(55.0, 80.0) == pytest.approx((0.95 + 0.2) / 2.0)
    assert s.detection_probability(80.1, 80.0) == 0.0
    far = SimulatedDetector(scenario(full_range_m=10.0, p_detect_at_range=0.0))
    high = CameraFrame(0.0, (26.4, 72.3, 79.0), NADIR, CAM)  # 79 m away, near the range
    assert sum(len(far.detect(high)) for _ in range(300)) < 15


def test_false_positives_land_inside_the_footprint_at_the_set_rate() -> None:
    detector = SimulatedDetector(scenario(targets=[], false_positive_rate=0.2))
    area = footprint(CAM, (0.0, 0.0, 20.0), NADIR)
    spurious = [d for i in range(1000) for d in detector.detect(frame(0.0, 0.0, i * 0.1))]
    assert len(spurious) / 1000 == pytest.approx(0.2, abs=0.04)
    assert all(area.contains(Point(d.x_m, d.y_m)) for d in spurious)


def test_same_seed_same_detections_other_seed_other_detections() -> None:
    def run(seed: int | None) -> list[tuple[float, float]]:
        detector = SimulatedDetector(scenario(false_positive_rate=0.3), seed=seed)
        return [(d.x_m, d.y_m) for i in range(50) for d in detector.detect(frame(26, 70, i))]

    assert run(None) == run(None) == run(3)
    assert run(None) != run(4)


def test_scenario_file_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "scenario.yaml"
    path.write_text("seed: 1\ntargets:\n  - {name: s1, x_m: 1.0, y_m: 2.0}\n")
    loaded = DetectionScenario.from_file(path)
    assert loaded.targets[0].x_m == 1.0 and loaded.seed == 1
    with pytest.raises(ConfigError, match="scenario"):
        DetectionScenario.from_dict({"targets": [], "p_detect_max": 2.0})
    path.write_text("- not a mapping\n")
    with pytest.raises(ConfigError):
        DetectionScenario.from_file(path)


def test_a_decoy_is_seen_only_for_its_first_detections() -> None:
    from companion.perception.camera import CameraModel, CameraPointing
    from companion.perception.detector import (
        CameraFrame,
        DetectionScenario,
        SimulatedDetector,
    )

    scenario = DetectionScenario.from_dict(
        {
            "targets": [],
            "decoys": [{"name": "shadow", "x_m": 0.0, "y_m": 0.0, "max_detections": 5}],
            "p_detect_max": 1.0,
            "false_positive_rate": 0.0,
        }
    )
    detector = SimulatedDetector(scenario, seed=3)
    camera = CameraModel.from_degrees(90.0, -90.0)
    frame = CameraFrame(0.0, (0.0, 0.0, 20.0), CameraPointing(0.0, -math.pi / 2), camera)
    seen = [len(detector.detect(frame)) for _ in range(20)]
    assert seen == [1] * 5 + [0] * 15
