"""Evaluation metrics against values computed by hand on hand-made records."""
import math
from pathlib import Path

import numpy as np
import pytest

from lego_drive.evaluate import aggregate, place_shares, point_polygon_distance, sample_metrics, trajectory_metrics

SQUARE = np.array([[10.0, -1.0], [14.0, -1.0], [14.0, 1.0], [10.0, 1.0]])


def test_point_polygon_distance():
    assert point_polygon_distance(SQUARE, np.array([12.0, 0.0])) == 0.0
    assert point_polygon_distance(SQUARE, np.array([17.0, 0.0])) == pytest.approx(3.0)
    assert point_polygon_distance(SQUARE, np.array([17.0, 5.0])) == pytest.approx(5.0)  # corner (14, 1): 3-4-5


def test_trajectory_metrics_of_a_line_and_a_circle():
    t = np.linspace(0, 6, 101)
    line = np.column_stack([10 * t, np.zeros_like(t)])
    smooth, jerk = trajectory_metrics(line, t[1] - t[0])
    assert smooth == pytest.approx(0.0, abs=1e-9) and jerk == pytest.approx(0.0, abs=1e-6)
    R, w = 20.0, 0.5
    circle = np.column_stack([R * np.sin(w * t), R * (1 - np.cos(w * t))])
    smooth, jerk = trajectory_metrics(circle, t[1] - t[0])
    assert smooth == pytest.approx(1 / R, rel=0.02)
    assert jerk == pytest.approx((R * w ** 3) ** 2, rel=0.1)  # |jerk| = R w^3 on a uniform circle


def _rec(obstacles):
    return {"obstacles": obstacles}


def test_sample_metrics_by_hand():
    cmd = {"goal": {"region_ego": SQUARE.tolist(), "point_ego": [12.0, 0.0]}, "type": "I"}
    rec = _rec([{"x_m": 20.0, "y_m": 0.0}, {"x_m": 12.0, "y_m": 4.0}])
    lanes = np.stack([np.column_stack([np.linspace(-10, 70, 41), np.zeros(41)])] * 3)
    pred = np.zeros((4, 4), bool)
    pred[:2, :2] = True
    gt = np.zeros((4, 4), bool)
    gt[:2, :] = True
    t = np.linspace(0, 6, 101)
    traj = np.column_stack([2 * t, np.zeros_like(t)])
    m = sample_metrics(rec, cmd, goal_ego=np.array([12.0, 0.5]), end_ego=np.array([15.5, 0.0]), traj_xy=traj,
                       dt=t[1] - t[0], pred_mask=pred, gt_mask=gt, goal_px=np.array([3.0, 4.0]),
                       gt_px=np.array([0.0, 0.0]), px_scale=2.0, lanes=lanes, lanes_valid=[True, False, False])
    assert m["min_fde_m"] == pytest.approx(math.hypot(3.5, 0.5))
    assert m["min_fde_gt_m"] == pytest.approx(3.5)
    assert m["sr_3m"] == 1.0 and m["sr_2m"] == 1.0  # 1.5 m beyond the region's far edge
    assert m["mask_iou"] == pytest.approx(4 / 8)
    assert m["goal_px_err"] == pytest.approx(10.0)
    assert m["goal_obstacle_m"] == pytest.approx(3.5)  # to (12, 4)
    assert m["goal_centroid_m"] == pytest.approx(0.5)
    assert m["goal_lane_centre_m"] == pytest.approx(0.5)
    far = sample_metrics(rec, cmd, np.array([12.0, 0.0]), np.array([18.5, 0.0]), traj, t[1] - t[0], pred, gt,
                         np.zeros(2), np.zeros(2), 1.0, lanes, [True, True, True])
    assert far["sr_3m"] == 0.0 and far["sr_2m"] == 0.0


def test_aggregate_by_type_and_wording():
    rows = [{"type": "I", "val_only": False, **{k: 1.0 for k in ("min_fde_m", "min_fde_gt_m", "smoothness",
                                                                 "mean_sq_jerk", "sr_3m", "sr_2m", "mask_iou",
                                                                 "goal_px_err", "goal_obstacle_m", "goal_centroid_m",
                                                                 "goal_lane_centre_m")}},
            {"type": "II", "val_only": True, **{k: 0.0 for k in ("min_fde_m", "min_fde_gt_m", "smoothness",
                                                                 "mean_sq_jerk", "sr_3m", "sr_2m", "mask_iou",
                                                                 "goal_px_err", "goal_centroid_m",
                                                                 "goal_lane_centre_m")}, "goal_obstacle_m": math.nan}]
    a = aggregate(rows)
    assert a["I"]["n"] == 1 and a["II"]["n"] == 1 and a["III"]["n"] == 0 and a["all"]["n"] == 2
    assert a["all"]["sr_3m"] == 0.5 and a["all"]["goal_obstacle_m"] == 1.0 and a["III"]["sr_3m"] is None
    assert a["wording"]["seen"]["sr_3m"] == 1.0 and a["wording"]["val_only"]["sr_3m"] == 0.0


def test_place_shares_per_kind_show_what_the_overall_share_hides():
    # overall 3 of 4 places in view found, 1 of 4 absent ones: every cafe in view missed all the same
    present = [("stop_at", 0.1), ("stop_bus_stop", 0.9), ("stop_bus_stop", 0.8), ("park_area", 0.4)]
    absent = [("stop_at", 0.39), ("stop_at", 0.0), ("stop_at", 0.7), ("park_area", 0.2)]
    r = place_shares(present, absent, threshold=0.4)
    assert (r["present_n"], r["present_seen"], r["absent_n"], r["absent_seen"]) == (4, 0.75, 4, 0.25)
    assert r["by_kind"]["stop_at"] == {"present_n": 1, "present_seen": 0.0, "absent_n": 3, "absent_seen": 0.3333}
    assert r["by_kind"]["stop_bus_stop"] == {"present_n": 2, "present_seen": 1.0, "absent_n": 0, "absent_seen": None}
    assert r["by_kind"]["park_area"]["present_seen"] == 1.0  # at the threshold is found
    assert place_shares([], [])["present_seen"] is None and place_shares([], [])["by_kind"] == {}


def test_model_names_and_paths_resolve_to_checkpoints(tmp_path):
    from lego_drive.evaluate import resolve_models
    from lego_drive.train import SHIPPED_DIR

    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "checkpoint.pt").write_bytes(b"")
    got = resolve_models("runs/x/decoupled/checkpoint.pt, other.pt,mine,e2e,nowhere", tmp_path)
    assert got == {"decoupled": Path("runs/x/decoupled/checkpoint.pt"), "other": Path("other.pt"),
                   "mine": tmp_path / "mine" / "checkpoint.pt",
                   "e2e": SHIPPED_DIR / "lego_drive_e2e.pt",  # a name not under runs: the shipped model
                   "nowhere": tmp_path / "nowhere" / "checkpoint.pt"}  # neither: evaluate says it is missing
