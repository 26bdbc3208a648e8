"""Goal masks and pixels drawn from ego-frame ground polygons through a stored camera, at any resolution.

The dataset stores the goal region as a polygon, not as pixels, so a model can train at
whatever resolution it likes: scale the camera, project, fill. The same function draws the
PNG the dataset ships for looking at, so the two never disagree.
"""
from __future__ import annotations

import cv2
import numpy as np

from lego_protocol.camera import CameraModel

NEAR_M = 0.5  # the renderer's near plane
SHIFT = 2  # sub-pixel bits for cv2.fillPoly


def camera_from_dict(d: dict) -> CameraModel:
    return CameraModel(int(d["width_px"]), int(d["height_px"]), np.asarray(d["K"], float),
                       np.asarray(d["T_cam_from_ego"], float))


def camera_to_dict(cam: CameraModel) -> dict:
    return {"width_px": cam.width_px, "height_px": cam.height_px, "K": np.round(cam.K, 6).tolist(),
            "T_cam_from_ego": np.round(cam.T_cam_from_ego, 6).tolist()}


def scaled_camera(cam: CameraModel, width_px: int, height_px: int) -> CameraModel:
    """The same camera seen at another resolution (a resized image has these intrinsics)."""
    sx, sy = width_px / cam.width_px, height_px / cam.height_px
    K = cam.K.copy()
    K[0, :] *= sx
    K[1, :] *= sy
    return CameraModel(width_px, height_px, K, cam.T_cam_from_ego)


def _clip_near(P: np.ndarray) -> np.ndarray:
    out = []
    for i in range(len(P)):
        a, b = P[i], P[(i + 1) % len(P)]
        if a[2] >= NEAR_M:
            out.append(a)
        if (a[2] >= NEAR_M) != (b[2] >= NEAR_M):
            out.append(a + (NEAR_M - a[2]) / (b[2] - a[2]) * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def ground_polygon_pixels(cam: CameraModel, poly_ego) -> np.ndarray | None:
    """Float pixel polygon of a ground (z=0) polygon in the ego frame, clipped at the near plane."""
    poly = np.asarray(poly_ego, float).reshape(-1, 2)
    P = cam.ego_to_cam(np.column_stack([poly, np.zeros(len(poly))]))
    if len(P) < 3 or P[:, 2].max() < NEAR_M:
        return None
    if P[:, 2].min() < NEAR_M:
        P = _clip_near(P)
        if len(P) < 3:
            return None
    return np.clip(cam.cam_to_pixels(P), -1e5, 1e5)


def goal_mask(cam: CameraModel, region_ego) -> np.ndarray:
    """uint8 mask (0/255) of the goal region as the camera sees it (ground plane, no occlusion)."""
    mask = np.zeros((cam.height_px, cam.width_px), np.uint8)
    px = ground_polygon_pixels(cam, region_ego)
    if px is not None:
        cv2.fillPoly(mask, [np.round(px * (1 << SHIFT)).astype(np.int32)], 255, cv2.LINE_8, shift=SHIFT)
    return mask


def goal_pixel(cam: CameraModel, point_ego) -> np.ndarray:
    """(u, v) of a ground point in the ego frame; NaN behind the camera."""
    uv, front = cam.project(np.array([[float(point_ego[0]), float(point_ego[1]), 0.0]]))
    return uv[0] if front[0] else np.array([np.nan, np.nan])


def mask_centroid_px(mask: np.ndarray) -> np.ndarray:
    """(u, v) centroid of a mask's pixels; NaN for an empty mask."""
    vs, us = np.nonzero(mask)
    if len(us) == 0:
        return np.array([np.nan, np.nan])
    return np.array([us.mean(), vs.mean()])
