"""Shaded boxes drawn into a frame, many at once: the town's solids (buildings, trees, lamp posts,
shelters, signal heads) and the road users. Projection, culling, back-face tests and shading are
done for every box in one batch of array operations; only the fills are a loop, one per visible face.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cosim import labels as L
from cosim.lighting import BOX_GAIN, fog_weight, headlight_beam
from cosim.looks import Look
from cosim.solids import Box

NEAR_M = 0.5
SUN = np.array([0.45, 0.30, 0.84]) / np.linalg.norm([0.45, 0.30, 0.84])
# faces of a box by corner index (corners: front-left, rear-left, rear-right, front-right; +4 on top)
FACES = np.array([(4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)])
GLOW = {"": 0, "on": 1, "lamps": 2}
MIN_PX = 0.6  # a box under this many pixels across either way is not drawn
MIN_AREA_PX = 0.5  # nor a face of under this many square pixels
# faces larger than this are filled without antialiasing: it costs them 70 % more time, and a
# building's facade is where most of a city frame's fill time goes
AA_MAX_AREA_PX = 2500.0


# corners: front-left, rear-left, rear-right, front-right (FACES indexes them; +4 on top)
_SIGNS = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)


def corners_of(params: np.ndarray) -> np.ndarray:
    """(B, 8, 3) corners of boxes given as BoxBatch.params rows."""
    cx, cy, yaw, hl, hw, z0, top = params.T
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    lx, ly = _SIGNS[:, 0] * hl[:, None], _SIGNS[:, 1] * hw[:, None]
    out = np.empty((len(params), 8, 3))
    out[:, :4, 0] = out[:, 4:, 0] = cx[:, None] + lx * c - ly * s
    out[:, :4, 1] = out[:, 4:, 1] = cy[:, None] + lx * s + ly * c
    out[:, :4, 2] = z0[:, None]
    out[:, 4:, 2] = top[:, None]
    return out


@dataclass
class BoxBatch:
    """Boxes as arrays: corners (B, 8, 3); per box centre x, y, yaw, half length, half width, z0,
    top (B, 7); colour (B, 3); label, glow code (GLOW; 3: a signal lamp) (B,)."""

    corners: np.ndarray
    params: np.ndarray
    colours: np.ndarray
    labels: np.ndarray
    glow: np.ndarray

    @staticmethod
    def of(boxes: list[Box]) -> "BoxBatch":
        n = len(boxes)
        params = np.array([(b.centre[0], b.centre[1], b.yaw, b.length / 2, b.width / 2, b.z0, b.z0 + b.height)
                           for b in boxes]).reshape(n, 7)
        corners = corners_of(params)
        colours = np.array([b.colour for b in boxes], float).reshape(n, 3)
        labels = np.array([b.label for b in boxes], np.uint8)
        glow = np.array([3 if b.signal else GLOW[b.glow] for b in boxes], np.int8)
        return BoxBatch(corners, params, colours, labels, glow)

    def __len__(self) -> int:
        return len(self.labels)

    def take(self, idx: np.ndarray) -> "BoxBatch":
        return BoxBatch(self.corners[idx], self.params[idx], self.colours[idx], self.labels[idx], self.glow[idx])

    @staticmethod
    def concat(parts: list["BoxBatch"]) -> "BoxBatch":
        return BoxBatch(*(np.concatenate([getattr(p, f) for p in parts])
                          for f in ("corners", "params", "colours", "labels", "glow")))


@dataclass
class StaticBoxes:
    """A town's solid objects for drawing: all their boxes as one batch, and per group (an object: a
    building, a tree, a shelter) its boxes' range, centre, reach (centre to the farthest corner) and
    whether it is sorted by its far side (a building: what stands before its facade is drawn after it),
    and its top."""

    batch: BoxBatch
    starts: np.ndarray  # (G + 1,) group g is boxes starts[g]:starts[g + 1]
    centres: np.ndarray  # (G, 2)
    reach: np.ndarray  # (G,)
    by_far_side: np.ndarray  # (G,) bool
    top: np.ndarray  # (G,) the highest point, m
    signals: list  # (box index, (tl id, link index), colour) of every signal lamp

    def unlit(self, tl_states: dict) -> np.ndarray:
        """(B,) bool: the signal lamps that are dark now (their housing shows instead)."""
        out = np.zeros(len(self.batch), bool)
        for i, tl, colour in self.signals:
            out[i] = tl_states.get(tl) != colour
        return out

    @staticmethod
    def of(groups: list[list[Box]]) -> "StaticBoxes":
        groups = [g for g in groups if g]
        batch = BoxBatch.of([b for g in groups for b in g])
        starts = np.cumsum([0] + [len(g) for g in groups])
        centres = np.array([g[0].centre for g in groups], float).reshape(-1, 2)
        reach = np.array([np.hypot(*(batch.corners[a:b, :, :2].reshape(-1, 2) - c).T).max()
                          for a, b, c in zip(starts[:-1], starts[1:], centres)]).reshape(-1)
        far = np.array([g[0].label == L.BUILDING for g in groups], bool)
        flat = [b for g in groups for b in g]
        signals = [(i, b.tl, b.signal) for i, b in enumerate(flat) if b.signal]
        top = np.array([max(b.z0 + b.height for b in g) for g in groups]).reshape(-1)
        return StaticBoxes(batch, starts, centres, reach, far, top, signals)


def shade(look: Look, colours: np.ndarray, ndotl: np.ndarray, beam: np.ndarray, fog: np.ndarray,
          emissive: np.ndarray) -> np.ndarray:
    """Face colours (B, F, 3) of boxes of `colours` (B, 3): lit by the sun (`ndotl`, (B, F)) and the
    ego's beam (B,), then fogged (B,); emissive boxes (B,) shine at their own colour."""
    k = look.ambient + look.diffuse * np.maximum(ndotl, 0.0)
    if look.headlights:
        k = k + BOX_GAIN * beam[:, None]
    k = np.where(emissive[:, None], 1.0, k)
    c = colours[:, None, :] * k[..., None] * np.array(look.tint)
    if look.fog_m > 0:
        f = fog[:, None, None]
        c = c * (1 - f) + np.array(look.fog_colour) * f
    return np.minimum(c, 255.0)


def clip_near(P: np.ndarray) -> np.ndarray:
    """A polygon (N, 3) in camera coordinates clipped to z >= NEAR_M."""
    out = []
    n = len(P)
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        ina, inb = a[2] >= NEAR_M, b[2] >= NEAR_M
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR_M - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def draw_batch(img, lab, bb: BoxBatch, dists: np.ndarray, hidden: np.ndarray, M, t, cam_pos, pose, K,
               width_px: int, look: Look, shift: int) -> None:
    """Draw the boxes of `bb` in their order (far to near) from the camera at `cam_pos` (world) with
    rotation `M` and translation `t`; `dists` (B,) their distances (fog); `hidden` (B,) not drawn."""
    P = (bb.corners.reshape(-1, 3) @ M.T + t).reshape(-1, 8, 3)
    z = P[:, :, 2]
    zc = np.maximum(z, NEAR_M)
    xr, yr = P[:, :, 0] / zc, P[:, :, 1] / zc
    half = width_px / (2 * K[0, 0]) * 1.05
    keep = (z.max(1) >= NEAR_M) & ~np.all(xr > half, 1) & ~np.all(xr < -half, 1)
    keep &= ~np.all(yr < -K[1, 2] / K[1, 1] * 1.05, 1)  # wholly above the top of the frame
    keep &= ((xr.max(1) - xr.min(1)) * K[0, 0] > MIN_PX) | ((yr.max(1) - yr.min(1)) * K[1, 1] > MIN_PX)
    keep &= ~hidden
    idx = np.flatnonzero(keep)
    if not len(idx):
        return
    P, par = P[idx], bb.params[idx]
    cx, cy, yaw, hl, hw, z0, top = par.T
    c, s = np.cos(yaw), np.sin(yaw)
    ex, ey = cam_pos[0] - cx, cam_pos[1] - cy
    # outward normals (x, y) and plane offsets of the top, left, rear, right and front faces
    nx = np.stack([np.zeros_like(c), -s, -c, s, c], 1)
    ny = np.stack([np.zeros_like(c), c, -s, -c, s], 1)
    off = np.stack([np.zeros_like(c), hw, hl, hw, hl], 1)
    visible = nx * ex[:, None] + ny * ey[:, None] > off
    visible[:, 0] = cam_pos[2] > top
    ndotl = nx * SUN[0] + ny * SUN[1]
    ndotl[:, 0] = SUN[2]
    g = bb.glow[idx]
    emissive = (g == 1) | (g == 3) | ((g == 2) & look.lamps)
    beam = np.zeros(len(idx))
    if look.headlights:
        ca, sa = np.cos(pose[2]), np.sin(pose[2])
        rx, ry = cx - pose[0], cy - pose[1]
        beam = headlight_beam(rx * ca + ry * sa, -rx * sa + ry * ca)
    fog = fog_weight(dists[idx], look.fog_m) if look.fog_m > 0 else np.zeros(len(idx))
    cols = shade(look, bb.colours[idx], ndotl, beam, fog, emissive).tolist()
    whole = P[:, :, 2].min(1) >= NEAR_M
    uv = np.clip(P[:, :, :2] / np.maximum(P[:, :, 2:3], NEAR_M) * (K[0, 0], K[1, 1]) + K[:2, 2], -1e5, 1e5)
    # a face seen edge-on or far away covers under MIN_AREA_PX: not drawn (its neighbours cover it)
    q = uv[:, FACES]  # (B, 5, 4, 2)
    area = 0.5 * np.abs(np.sum(q[..., 0] * np.roll(q[..., 1], -1, 2) - np.roll(q[..., 0], -1, 2) * q[..., 1], 2))
    visible &= (area >= MIN_AREA_PX) | ~whole[:, None]
    polys = np.ascontiguousarray(np.round(q * (1 << shift)), dtype=np.int32)  # (B, 5, 4, 2)
    smooth = (area < AA_MAX_AREA_PX) & whole[:, None]  # a face cut by the near plane is large
    js, fs = np.nonzero(visible)  # box by box (far to near), each box's faces
    labels = bb.labels[idx][js].tolist()
    lines = np.where(smooth[js, fs], cv2.LINE_AA, cv2.LINE_8).tolist()
    cut = (~whole[js]).tolist()
    for k, (j, f) in enumerate(zip(js.tolist(), fs.tolist())):
        if cut[k]:
            Pf = clip_near(P[j, FACES[f]])
            if len(Pf) < 3:
                continue
            poly = np.round(np.clip(Pf[:, :2] / Pf[:, 2:3] * (K[0, 0], K[1, 1]) + K[:2, 2], -1e5, 1e5)
                            * (1 << shift)).astype(np.int32)
        else:
            poly = polys[j, f]
        cv2.fillConvexPoly(img, poly, cols[j][f], lines[k], shift=shift)
        if lab is not None:
            cv2.fillConvexPoly(lab, poly, labels[k], cv2.LINE_8, shift=shift)
