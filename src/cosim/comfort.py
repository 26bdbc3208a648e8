"""Comfort of a driven trajectory: acceleration, jerk, lateral acceleration and the paper's smoothness."""
from __future__ import annotations

import numpy as np

from cosim.annotate import Goal
from cosim.world import STEP_S


def comfort_metrics(speed_mps, yaw_rad, xy, goal: Goal | None = None) -> dict:
    """Comfort metrics of the driven trajectory, sampled every simulation step.

    `smoothness_mps2` is our reading of the paper's smoothness ("how gradually the trajectory
    approaches the goal"): the RMS of the second time derivative of the distance to the goal.
    """
    v = np.asarray(speed_mps)
    if len(v) < 4:
        return {"mean_abs_jerk_mps3": 0.0, "mean_abs_accel_mps2": 0.0, "mean_speed_mps": 0.0,
                "smoothness_mps2": 0.0}
    a = np.diff(v) / STEP_S
    jerk = np.diff(a) / STEP_S
    yaw = np.unwrap(np.asarray(yaw_rad))
    lat = v[1:] * np.diff(yaw) / STEP_S
    out = {"mean_abs_jerk_mps3": float(np.mean(np.abs(jerk))), "mean_abs_accel_mps2": float(np.mean(np.abs(a))),
           "mean_abs_lat_accel_mps2": float(np.mean(np.abs(lat))), "mean_speed_mps": float(np.mean(v)),
           "smoothness_mps2": 0.0}
    if goal is not None:
        dist = np.hypot(*(np.asarray(xy) - goal.point).T)
        out["smoothness_mps2"] = float(np.sqrt(np.mean((np.diff(dist, 2) / STEP_S**2) ** 2)))
    return out
