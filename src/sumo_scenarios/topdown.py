"""Top-down pictures of a net, its landmarks and (optionally) what happened on it."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sumo_scenarios.netmap import NetMap

POI_COLOURS_BGR = {"food_stall": (40, 60, 220), "gas_station": (0, 200, 255), "cafe": (40, 90, 140)}
LANDMARK_COLOURS_BGR = {"bus_stop": (200, 120, 20), "parking": (60, 170, 60)}


@dataclass
class Canvas:
    """An image with a world-to-pixel mapping (y up in the world, down in the image)."""

    image: np.ndarray
    origin: np.ndarray  # world point at pixel (0, 0)
    px_per_m: float

    @staticmethod
    def fit(bounds_min, bounds_max, max_px: int = 1400, margin_m: float = 20.0) -> "Canvas":
        lo = np.asarray(bounds_min, float) - margin_m
        hi = np.asarray(bounds_max, float) + margin_m
        scale = max_px / max(hi - lo)
        w, h = (np.ceil((hi - lo) * scale)).astype(int)
        img = np.full((h, w, 3), (228, 234, 226), np.uint8)
        return Canvas(img, np.array([lo[0], hi[1]]), scale)

    def px(self, pts) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(pts, float))
        return np.stack([(pts[:, 0] - self.origin[0]) * self.px_per_m,
                         (self.origin[1] - pts[:, 1]) * self.px_per_m], axis=1)

    def _int(self, pts):
        return np.round(self.px(pts) * 4).astype(np.int32)  # 2 bits of sub-pixel precision

    def fill(self, poly, colour) -> None:
        cv2.fillPoly(self.image, [self._int(poly)], colour, cv2.LINE_AA, shift=2)

    def line(self, pts, colour, thickness: int = 1) -> None:
        cv2.polylines(self.image, [self._int(pts)], False, colour, thickness, cv2.LINE_AA, shift=2)

    def dot(self, p, colour, radius_px: int = 4) -> None:
        c = self.px(p)[0]
        cv2.circle(self.image, (int(c[0]), int(c[1])), radius_px, colour, -1, cv2.LINE_AA)

    def text(self, p, s: str, colour=(20, 20, 20)) -> None:
        c = self.px(p)[0]
        cv2.putText(self.image, s, (int(c[0]) + 5, int(c[1]) - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    colour, 1, cv2.LINE_AA)


def net_bounds(nm: NetMap) -> tuple[np.ndarray, np.ndarray]:
    pts = np.vstack([ln.shape for ln in nm.lanes.values()])
    return pts.min(axis=0), pts.max(axis=0)


def draw_net(nm: NetMap, canvas: Canvas, labels: bool = True) -> Canvas:
    for j in nm.junctions.values():
        if len(j.shape) >= 3:
            canvas.fill(j.shape, (120, 120, 120))
    for ln in nm.lanes.values():
        colour = (120, 120, 120) if ln.allows_car else (185, 185, 190)
        if ln.function in ("normal", "internal") or ln.function == "walkingarea":
            canvas.fill(nm.lane_polygon(ln.id), colour)
    for ln in nm.lanes.values():
        if ln.function == "normal" and ln.allows_car:
            canvas.line(ln.shape, (235, 235, 235), 1)
    for pa in nm.parking_areas.values():
        canvas.fill(nm.parking_polygon(pa), LANDMARK_COLOURS_BGR["parking"])
        if labels:
            canvas.text(nm.parking_polygon(pa).mean(axis=0), pa.id)
    for bs in nm.bus_stops.values():
        canvas.fill(nm.bus_stop_polygon(bs), LANDMARK_COLOURS_BGR["bus_stop"])
        if labels:
            canvas.text(nm.bus_stop_polygon(bs).mean(axis=0), bs.id)
    for poi in nm.pois.values():
        canvas.dot((poi.x_m, poi.y_m), POI_COLOURS_BGR.get(poi.type, (200, 0, 200)), 6)
        if labels:
            canvas.text((poi.x_m, poi.y_m), poi.type)
    return canvas


def town_picture(nm: NetMap, max_px: int = 1400, title: str = "") -> np.ndarray:
    canvas = Canvas.fit(*net_bounds(nm), max_px=max_px)
    draw_net(nm, canvas)
    if title:
        cv2.putText(canvas.image, title, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
    return canvas.image
