"""A camera-only lane keeper: the lane markings in the frame and the ego speed, nothing else.

lego-drive run --town grid --command "Keep the lane" --agent examples.lane_keeper:make
"""
import numpy as np

from lego_protocol import Observation, Plan
from lego_protocol.frames import decode_frame


class LaneKeeper:
    track = "sensors"  # the frame, the camera model, the ego state; no lanes, no obstacles
    reads_goal_hint = False
    name = "lane-keeper"

    def __init__(self, cruise_mps: float = 7.0, accel_mps2: float = 1.5, half_lane_m: float = 1.6):
        self.cruise, self.accel, self.half = cruise_mps, accel_mps2, half_lane_m

    def lane_centre_m(self, obs: Observation) -> tuple[float, float]:
        """(ahead, left) of the lane's centre: the markings nearest each side, seen on the ground."""
        grey = decode_frame(obs).mean(axis=2)
        h, w = grey.shape
        rows = np.arange(int(0.55 * h), int(0.8 * h), 4)
        marks = [(c, r) for r in rows for c in np.flatnonzero(grey[r] > np.median(grey[r]) + 60)]
        if not marks:
            return 12.0, 0.0
        ground = obs.camera.pixel_to_ground(np.array(marks, float))
        left, right = ground[ground[:, 1] > 0.3], ground[ground[:, 1] < -0.3]
        y_l = left[:, 1].min() if len(left) else 9.0  # 9 m: no marking on that side
        y_r = right[:, 1].max() if len(right) else -9.0
        if y_l - y_r < 3 * self.half:  # both sides of one lane: its middle
            y = (y_l + y_r) / 2
        else:  # one side only (the other a kerb, or a gap in the dashes): half a lane from it
            y = y_l - self.half if y_l < -y_r else y_r + self.half
        return float(np.nanmedian(ground[:, 0])), float(np.clip(y, -self.half, self.half))

    def __call__(self, obs: Observation) -> Plan:
        ahead, left = self.lane_centre_m(obs)
        t = np.arange(61) * 0.1
        v = np.minimum(obs.snapshot.ego.speed_mps + self.accel * t, self.cruise)
        x = np.concatenate([[0.0], np.cumsum(v[1:] * 0.1)])
        y = left * np.minimum(x / max(ahead, 1.0), 1.0) ** 2
        return Plan(obs.run_id, obs.step, t, x, y, v, ahead, left, agent=self.name)


def make(**options) -> LaneKeeper:
    return LaneKeeper(**options)
