"""Pinhole camera model (OpenCV convention: x right, y down, z forward) mounted on the ego."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Ego frame (x forward, y left, z up) to the unrotated camera frame (x right, y down, z forward).
_EGO_TO_CAM_AXES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics K and the camera-from-ego transform, carried in every frame."""

    width_px: int
    height_px: int
    K: np.ndarray = field(metadata={"dtype": "float64", "shape": (3, 3)})  # pinhole intrinsics
    # 4x4: a point in the ego frame (x forward, y left, z up, m) to the camera's (x right, y down, z forward)
    T_cam_from_ego: np.ndarray = field(metadata={"dtype": "float64", "shape": (4, 4)})

    @staticmethod
    def front(width_px: int = 640, height_px: int = 480, hfov_deg: float = 90.0,
              mount_x_m: float = 1.6, mount_z_m: float = 1.5, pitch_down_deg: float = 6.0) -> "CameraModel":
        """A forward camera behind the windscreen; the field of view is kept for any resolution."""
        if width_px < 16 or height_px < 16:
            raise ValueError(f"camera resolution {width_px}x{height_px} is too small")
        f = (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        K = np.array([[f, 0.0, width_px / 2.0], [0.0, f, height_px / 2.0], [0.0, 0.0, 1.0]])
        p = math.radians(pitch_down_deg)
        R_pitch = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)], [0.0, math.sin(p), math.cos(p)]])
        R = R_pitch @ _EGO_TO_CAM_AXES
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ np.array([mount_x_m, 0.0, mount_z_m])
        return CameraModel(width_px, height_px, K, T)

    def ego_to_cam(self, pts_ego: np.ndarray) -> np.ndarray:
        """(N, 3) ego-frame points to camera-frame points."""
        return pts_ego @ self.T_cam_from_ego[:3, :3].T + self.T_cam_from_ego[:3, 3]

    def cam_to_pixels(self, pts_cam: np.ndarray) -> np.ndarray:
        z = pts_cam[:, 2:3]
        uv = (pts_cam[:, :2] / z) * np.array([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
        return uv

    def project(self, pts_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) and a mask of points in front of the camera."""
        pc = self.ego_to_cam(np.asarray(pts_ego, dtype=np.float64))
        front = pc[:, 2] > 1e-6
        uv = np.full((len(pc), 2), np.nan)
        uv[front] = self.cam_to_pixels(pc[front])
        return uv, front

    def pixel_to_ground(self, uv) -> np.ndarray:
        """Back-project pixels onto the ground plane z=0 in the ego frame (NaN above the horizon)."""
        uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        rays_cam = np.column_stack([(uv - self.K[:2, 2]) / np.array([self.K[0, 0], self.K[1, 1]]),
                                    np.ones(len(uv))])
        R, t = self.T_cam_from_ego[:3, :3], self.T_cam_from_ego[:3, 3]
        origin = -R.T @ t
        rays = rays_cam @ R  # = (R.T @ ray_cam) per row
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = -origin[2] / rays[:, 2]
        pts = origin[None, :] + lam[:, None] * rays
        pts[lam <= 0] = np.nan
        return pts[:, :2]
