"""Pure numpy geometry shared by every layer: polylines, poses, boxes, polygons.

Frames: a pose is (x_m, y_m, yaw_rad) with yaw counter-clockwise from +x. "Left" offsets are
positive. Nothing here knows about SUMO except the two angle conversions at the bottom.
"""
from __future__ import annotations

import math

import numpy as np


def as_points(p) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"expected an (N, 2) array of points, got shape {a.shape}")
    return a


def cumulative_length(poly: np.ndarray) -> np.ndarray:
    """Arc length at each vertex, starting at 0."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def dedupe(poly: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Drop consecutive duplicate vertices (they have no tangent)."""
    if len(poly) < 2:
        return poly
    keep = np.concatenate([[True], np.hypot(*np.diff(poly, axis=0).T) > eps])
    return poly[keep]


def interpolate(poly: np.ndarray, s) -> tuple[np.ndarray, np.ndarray]:
    """Points and tangent headings (rad) at arc lengths `s`, extrapolating linearly past the ends."""
    poly = dedupe(as_points(poly))
    return _interpolate(poly, cumulative_length(poly), s)


def _interpolate(poly: np.ndarray, cl: np.ndarray, s) -> tuple[np.ndarray, np.ndarray]:
    s = np.atleast_1d(np.asarray(s, dtype=np.float64))
    i = np.clip(np.searchsorted(cl, s, side="right") - 1, 0, len(poly) - 2)
    d = poly[i + 1] - poly[i]
    seg = np.maximum(cl[i + 1] - cl[i], 1e-12)
    t = (s - cl[i]) / seg
    pts = poly[i] + d * t[:, None]
    return pts, np.arctan2(d[:, 1], d[:, 0])


def offset(poly: np.ndarray, d: float) -> np.ndarray:
    """The polyline shifted by `d` metres to its left (negative: right), mitred at vertices."""
    poly = dedupe(as_points(poly))
    if len(poly) < 2:
        return poly.copy()
    t = np.diff(poly, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    n_seg = np.stack([-t[:, 1], t[:, 0]], axis=1)
    n = np.empty_like(poly)
    n[0], n[-1] = n_seg[0], n_seg[-1]
    if len(poly) > 2:
        m = n_seg[:-1] + n_seg[1:]
        m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12)
        cos_half = np.clip(np.sum(m * n_seg[1:], axis=1), 0.3, 1.0)
        n[1:-1] = m / cos_half[:, None]
    return poly + d * n


class PreparedPolyline:
    """A polyline with its segments worked out once, for a point projected onto it at every step
    (`project` gives the same numbers; this skips the per-call set-up)."""

    __slots__ = ("poly", "a", "ab", "L", "cl", "seglen")

    def __init__(self, poly: np.ndarray):
        poly = dedupe(as_points(poly))
        if len(poly) < 2:
            raise ValueError("cannot project onto a polyline with fewer than two distinct points")
        self.poly = poly
        self.a = poly[:-1]
        self.ab = poly[1:] - self.a
        self.L = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        self.cl = cumulative_length(poly)
        self.seglen = np.sqrt(self.L)

    def interpolate(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Points and tangent headings at arc lengths `s`, as `interpolate`."""
        return _interpolate(self.poly, self.cl, s)

    def project(self, pts) -> tuple[np.ndarray, np.ndarray]:
        """Frenet coordinates (s along, d to the left) of points, as `project`."""
        a, ab, L = self.a, self.ab, self.L
        pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
        ap = pts[:, None, :] - a[None]
        t = np.einsum("kij,ij->ki", ap, ab) / L
        tc = np.clip(t, 0.0, 1.0)
        foot = a[None] + tc[..., None] * ab[None]
        dist2 = np.sum((pts[:, None, :] - foot) ** 2, axis=2)
        k = np.argmin(dist2, axis=1)
        rows = np.arange(len(pts))
        tk = tc[rows, k]
        # only a point whose nearest foot is an end vertex projects onto the extended end segment
        before = (k == 0) & (t[rows, 0] < 0.0)
        after = (k == len(ab) - 1) & (t[rows, -1] > 1.0)
        tk = np.where(before | after, t[rows, k], tk)
        s = self.cl[k] + tk * self.seglen[k]
        cross = ab[k, 0] * ap[rows, k, 1] - ab[k, 1] * ap[rows, k, 0]
        foot_k = a[k] + tk[:, None] * ab[k]
        d = np.sign(cross) * np.hypot(*(pts - foot_k).T)
        return s, d


def project(poly: np.ndarray, pts) -> tuple[np.ndarray, np.ndarray]:
    """Frenet coordinates (s along, d to the left) of points relative to a polyline.

    Points beyond the ends project onto the extended first/last segment, so s may be
    negative or exceed the length.
    """
    return PreparedPolyline(poly).project(pts)


def sub_polyline(poly: np.ndarray, s0: float, s1: float, step: float | None = None) -> np.ndarray:
    """The piece of a polyline between arc lengths s0 < s1 (clipped to the polyline)."""
    poly = dedupe(as_points(poly))
    cl = cumulative_length(poly)
    s0, s1 = max(s0, 0.0), min(s1, cl[-1])
    if s1 <= s0:
        p, _ = interpolate(poly, [s0])
        return np.vstack([p, p])
    inner = poly[(cl > s0) & (cl < s1)]
    ends, _ = interpolate(poly, [s0, s1])
    out = np.vstack([ends[:1], inner, ends[1:]])
    if step is not None:
        out = resample(out, step)
    return out


def resample(poly: np.ndarray, step: float) -> np.ndarray:
    poly = dedupe(as_points(poly))
    cl = cumulative_length(poly)
    n = max(int(math.ceil(cl[-1] / step)), 1)
    pts, _ = interpolate(poly, np.linspace(0.0, cl[-1], n + 1))
    return pts


def band_polygon(centre: np.ndarray, half_width_left: float, half_width_right: float) -> np.ndarray:
    """Closed polygon of the band between offsets +left and -right of a centre line."""
    return np.vstack([offset(centre, half_width_left), offset(centre, -half_width_right)[::-1]])


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    poly = as_points(poly)
    x, y = poly[:, 0], poly[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-9:
        return poly.mean(axis=0)
    return np.array([((x + xs) * cross).sum(), ((y + ys) * cross).sum()]) / (6.0 * area)


def points_in_polygon(poly: np.ndarray, pts) -> np.ndarray:
    """Even-odd rule point-in-polygon test, vectorised over points."""
    poly = as_points(poly)
    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    x, y = pts[:, 0:1], pts[:, 1:2]
    x1, y1 = poly[:, 0], poly[:, 1]
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    cond = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return (np.sum(cond & (x < xint), axis=1) % 2) == 1


def rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def world_to_local(pts, pose) -> np.ndarray:
    """World points into the frame of `pose` = (x, y, yaw)."""
    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    x, y, yaw = pose
    return (pts - np.array([x, y])) @ rot(yaw)


def local_to_world(pts, pose) -> np.ndarray:
    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    x, y, yaw = pose
    return pts @ rot(yaw).T + np.array([x, y])


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def box_corners(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of an oriented box, counter-clockwise from front-left."""
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ rot(yaw).T + np.array([cx, cy])


def gap_to_box(points, centres, fwd, length: float, width: float) -> np.ndarray:
    """Distance from each point (N, 2) to a box of `length` x `width` centred at `centres` (N, 2 or 2)
    facing the unit vectors `fwd` (N, 2 or 2); 0 inside."""
    rel = np.atleast_2d(np.asarray(points, float) - centres)
    fwd = np.atleast_2d(fwd)
    along = np.abs(rel[:, 0] * fwd[:, 0] + rel[:, 1] * fwd[:, 1]) - length / 2
    across = np.abs(rel[:, 1] * fwd[:, 0] - rel[:, 0] * fwd[:, 1]) - width / 2
    return np.hypot(np.maximum(along, 0.0), np.maximum(across, 0.0))


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex quadrilaterals given by their corners."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        axes = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        pa, pb = a @ axes.T, b @ axes.T
        if np.any((pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))):
            return False
    return True


def sumo_angle_to_yaw(angle_deg: float) -> float:
    """SUMO's angle (degrees clockwise from north) to yaw (rad, counter-clockwise from +x)."""
    a = math.radians(90.0 - angle_deg)
    return (a + math.pi) % (2 * math.pi) - math.pi  # wrap_angle's arithmetic on a float, without numpy


def yaw_to_sumo_angle(yaw_rad: float) -> float:
    return (90.0 - math.degrees(yaw_rad)) % 360.0
