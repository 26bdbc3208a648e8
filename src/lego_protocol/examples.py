"""Small, complete, valid messages for tests, benchmarks and documentation."""
from __future__ import annotations

import numpy as np

from lego_protocol.camera import CameraModel
from lego_protocol.messages import GoalHint, Observation, Plan
from lego_protocol.snapshot import EgoState, LaneLine, Landmark, Obstacle, Snapshot, TrafficLightAhead


def example_snapshot() -> Snapshot:
    line = LaneLine("e_0", np.column_stack([np.linspace(-50, 50, 11), np.zeros(11)]), np.linspace(-50, 50, 11))
    return Snapshot(7, 0.7, EgoState(1.0, 2.0, 0.3, 5.0, 0.1, 0.0, 4.6, 1.9, 2.8, 0.9, "e_0"), line, [line], [],
                    4.8, -1.6, [Obstacle("v1", "car", 10.0, 0.0, 0.0, 5.0, 0.0, 4.5, 1.8, False)],
                    [Landmark("bs", "bus_stop", 20.0, -3.0, np.zeros((4, 2)))], [TrafficLightAhead("J", 30.0, "r")])


def example_observation(encoding: str = "raw", width_px: int = 32, height_px: int = 24,
                        image: np.ndarray | None = None) -> Observation:
    cam = CameraModel.front(width_px, height_px)
    if image is None:
        image = np.zeros((height_px, width_px, 3), np.uint8)
    if encoding == "raw":
        data = np.ascontiguousarray(image).tobytes()
    else:
        import cv2

        data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
    hint = GoalHint(12.0, 0.5, 0.0, "stop", 0.0, np.ones((4, 2)))
    return Observation("run1", 7, 0.7, "Stop at the bus stop", "stop_bus_stop", cam, encoding, data,
                       example_snapshot(), hint)


def example_plan(run_id: str = "run1", step: int = 7) -> Plan:
    t = np.arange(61) * 0.1
    return Plan(run_id, step, t, t * 2, np.zeros_like(t), np.full_like(t, 2.0), 3.0, 0.0, True)
