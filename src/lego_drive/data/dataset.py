"""`LegoDriveDataset`: one (frame, command) pair per item, at any resolution, as tensors.

No libsumo: the goal mask is drawn from the stored ego-frame polygon through the stored
camera scaled to the asked resolution, so a model can train at 160x120 or 640x480 from the
same files.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from lego_drive.data.projection import camera_from_dict, goal_mask, goal_pixel, scaled_camera
from lego_drive.data.records import PAPER_TYPES, read_index

LANE_S_M = np.linspace(-10.0, 70.0, 41)  # where each lane line is sampled, metres along it (goals reach 60 m)
MAX_OBSTACLES = 5
OBSTACLE_KEYS = ("x_m", "y_m", "heading_rad", "vx_mps", "vy_mps", "length_m", "width_m", "parked")


def lane_points(lane: dict | None) -> tuple[np.ndarray, bool]:
    """A lane centre line resampled at `LANE_S_M`, straight on beyond its stored ends, and whether it exists."""
    if not lane or len(lane["centre"]) < 2:
        return np.zeros((len(LANE_S_M), 2), np.float32), False
    c = np.asarray(lane["centre"], float)
    s = np.asarray(lane["s_m"], float)
    keep = np.r_[True, np.diff(s) > 1e-6]
    c, s = c[keep], s[keep]
    if len(s) < 2:
        return np.zeros((len(LANE_S_M), 2), np.float32), False
    out = np.column_stack([np.interp(LANE_S_M, s, c[:, 0]), np.interp(LANE_S_M, s, c[:, 1])])
    for end, nxt, sign in ((-1, -2, 1.0), (0, 1, -1.0)):
        u = (c[end] - c[nxt]) / max(abs(s[end] - s[nxt]), 1e-6)
        out_of = LANE_S_M > s[-1] if sign > 0 else LANE_S_M < s[0]
        out[out_of] = c[end] + (LANE_S_M[out_of] - s[end])[:, None] * u
    return out.astype(np.float32), True


def scene_arrays(ego_lane: dict | None, left_lane: dict | None, right_lane: dict | None,
                 obstacles: list[dict]) -> dict[str, torch.Tensor]:
    """Lanes (3, 41, 2) ego/left/right with `lanes_valid`, obstacles (5, 8) with `obstacles_valid`: the
    scene tensors of one sample, from lane dicts (`centre`, `s_m`) and obstacle dicts (`OBSTACLE_KEYS`)."""
    lanes, valid = zip(lane_points(ego_lane), lane_points(left_lane), lane_points(right_lane))
    obs = np.zeros((MAX_OBSTACLES, len(OBSTACLE_KEYS)), np.float32)
    for k, ob in enumerate(obstacles[:MAX_OBSTACLES]):
        obs[k] = [float(ob[key]) for key in OBSTACLE_KEYS]
    return {"lanes": torch.from_numpy(np.stack(lanes)), "lanes_valid": torch.tensor(valid),
            "obstacles": torch.from_numpy(obs),
            "obstacles_valid": torch.arange(MAX_OBSTACLES) < min(len(obstacles), MAX_OBSTACLES)}


class LegoDriveDataset(Dataset):
    """Items: image (3,H,W) RGB in [0,1], text, mask (1,H,W) in {0,1}, goal pixel (u,v) at (W,H), goal point
    (x,y) in the ego frame (m), lanes (3,41,2) ego/left/right with `lanes_valid`, obstacles (5,8) with
    `obstacles_valid`, the paper type's index, the scaled camera K and T_cam_from_ego, and ids."""

    def __init__(self, root: str | Path, split: str = "train", width_px: int = 640, height_px: int = 480):
        self.root = Path(root)
        self.split_dir = self.root / split
        self.records = read_index(self.split_dir)
        self.size = (int(width_px), int(height_px))
        if min(self.size) < 16:
            raise ValueError(f"resolution {width_px}x{height_px} is too small")
        self.items = [(i, j) for i, r in enumerate(self.records) for j in range(len(r["commands"]))]

    def __len__(self) -> int:
        return len(self.items)

    def texts(self) -> list[str]:
        return sorted({c["text"] for r in self.records for c in r["commands"]})

    def __getitem__(self, idx: int) -> dict:
        fi, ci = self.items[idx]
        rec = self.records[fi]
        cmd = rec["commands"][ci]
        w, h = self.size
        img = cv2.imread(str(self.split_dir / rec["image"]), cv2.IMREAD_COLOR)
        if img is None:
            raise OSError(f"cannot read frame {self.split_dir / rec['image']}")
        if img.shape[1] != w or img.shape[0] != h:
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        cam = scaled_camera(camera_from_dict(rec["camera"]), w, h)
        mask = goal_mask(cam, cmd["goal"]["region_ego"])
        ln = rec["lanes"]
        scene = scene_arrays(ln["ego"], ln["left"][0] if ln["left"] else None, ln["right"][0] if ln["right"] else None,
                             rec["obstacles"])
        return {
            "image": torch.from_numpy(np.ascontiguousarray(img[:, :, ::-1].transpose(2, 0, 1))).float() / 255.0,
            "text": cmd["text"],
            "mask": torch.from_numpy(mask > 0).float()[None],
            "goal_px": torch.tensor(goal_pixel(cam, cmd["goal"]["point_ego"]), dtype=torch.float32),
            "goal_ego": torch.tensor(cmd["goal"]["point_ego"], dtype=torch.float32),
            **scene,
            "ego_speed_mps": torch.tensor(float(rec["ego"]["speed_mps"])),
            "road_m": torch.tensor([rec["lanes"]["road_right_m"], rec["lanes"]["road_left_m"]], dtype=torch.float32),
            "stops": cmd["goal"]["mode"] == "stop",
            "type": PAPER_TYPES.index(cmd["type"]),
            "mode": cmd["goal"]["mode"],
            "val_only_wording": bool(cmd["val_only_wording"]),
            "K": torch.from_numpy(cam.K).float(),
            "T_cam_from_ego": torch.from_numpy(cam.T_cam_from_ego).float(),
            "id": f"{rec['id']}/c{ci}",
        }
