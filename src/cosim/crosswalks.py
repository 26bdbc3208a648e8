"""Pedestrian crossings as boxes, and who is on one or stepping onto it.

One box per crossing lane of the net (its centre line's two ends, its width), found once per
world. The crossing check counts the ego driven over an occupied one, and the read-out tells a
privileged agent which crossings its lane line meets and whether anyone is on them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lego_protocol import geometry as geo

# a person this near a crossing's end, walking toward it along its axis, is stepping onto it
STEPPING_ON_M = 1.5
STEPPING_ON_MPS = 0.3  # ... and walking at least this fast (people waiting at the kerb are not)
STEPPING_ON_COS = 0.7  # ... and heading within about 45 degrees of the crossing's axis


@dataclass(frozen=True)
class CrossingBox:
    """A crossing's rectangle, world frame (m)."""

    edge_id: str  # SUMO's crossing edge (persons on it have it as their road id)
    centre: np.ndarray  # (2,)
    axis: np.ndarray  # unit vector along the crossing, from one kerb to the other
    half_length_m: float  # along the axis
    half_width_m: float  # across it (the stripes' depth along the road)

    def local(self, x, y):
        """(along, across): world points' offsets from the centre along the crossing and across it."""
        dx, dy = x - self.centre[0], y - self.centre[1]
        return dx * self.axis[0] + dy * self.axis[1], -dx * self.axis[1] + dy * self.axis[0]

    @property
    def corners(self) -> np.ndarray:
        heading = float(np.arctan2(self.axis[1], self.axis[0]))
        return geo.box_corners(*self.centre, heading, 2 * self.half_length_m, 2 * self.half_width_m)


def crossing_boxes(nm) -> list[CrossingBox]:
    """The net's crossings (`NetMap.crossings`), those with a centre line of two points or more."""
    out = []
    for ln in nm.crossings():
        if len(ln.shape) < 2:
            continue
        a, b = np.asarray(ln.shape[0], float), np.asarray(ln.shape[-1], float)
        length = float(np.hypot(*(b - a)))
        if length < 1e-6:
            continue
        out.append(CrossingBox(ln.edge_id, (a + b) / 2, (b - a) / length, length / 2, ln.width_m / 2))
    return out


def people_on(box: CrossingBox, persons) -> int:
    """How many of `persons` (`VehicleState`s, world frame) are on the crossing (SUMO walks them on
    its edge) or stepping onto it: within `STEPPING_ON_M` of an end, walking toward it along its axis."""
    n = 0
    for p in persons:
        if p.road_id == box.edge_id:
            n += 1
            continue
        if p.speed_mps < STEPPING_ON_MPS:
            continue
        along, across = (float(v) for v in box.local(p.x_m, p.y_m))
        if abs(across) > box.half_width_m or not box.half_length_m <= abs(along) <= box.half_length_m + STEPPING_ON_M:
            continue
        walking = float(np.cos(p.yaw_rad) * box.axis[0] + np.sin(p.yaw_rad) * box.axis[1])
        if -np.sign(along) * walking >= STEPPING_ON_COS:
            n += 1
    return n


def body_on(box: CrossingBox, xy: np.ndarray, heading_rad: np.ndarray, length_m: float, width_m: float,
            rear_overhang_m: float) -> np.ndarray:
    """Which of the rear-axle poses `xy` (N, 2) / `heading_rad` (N,), world frame, put a car's body
    on the crossing (a 5 x 3 grid of points over its box tested against the crossing's): the car's
    body, not its lane line, is what drives over a crossing, straight across it or past its edge."""
    along_body = np.linspace(-rear_overhang_m, length_m - rear_overhang_m, 5)
    across_body = np.linspace(-width_m / 2, width_m / 2, 3)
    u, w = np.meshgrid(along_body, across_body)
    u, w = u.ravel(), w.ravel()
    c, s = np.cos(heading_rad)[:, None], np.sin(heading_rad)[:, None]
    along, across = box.local(xy[:, :1] + c * u - s * w, xy[:, 1:] + s * u + c * w)
    inside = (np.abs(along) <= box.half_length_m) & (np.abs(across) <= box.half_width_m)
    return inside.any(axis=1)
