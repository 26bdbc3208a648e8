"""Front-camera frames drawn with OpenCV from the world state, plus a semantic label image.

Ground layers (roads, sidewalks, kerbs, bays, markings, crossings) are polygons on z=0, projected
in one batch per frame and clipped at the near plane; 3D things (vehicles, people, buildings,
trees, lamp posts, shelters, signal heads) are shaded boxes drawn far to near, with back faces
culled, so nothing is drawn through what stands in front of it. The town's boxes are projected
from corners computed once. Looks change colours, light and atmosphere (a wet road in rain, lamps
lit at dusk and night); rain streaks are drawn from the seed and the frame index, so frames repeat.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from cosim import labels as L
from cosim.lighting import GROUND_GAIN, fog_weight, headlight_beam
from cosim.looks import Look, get_look
from cosim.scene import StaticScene
from cosim.streetscape import KERB_HALF_WIDTH_M
from cosim.boxes import NEAR_M, BoxBatch, StaticBoxes, clip_near, draw_batch
from cosim.solids import vehicle_boxes
from lego_protocol import geometry as geo
from lego_protocol.camera import CameraModel

FAR_M = 300.0  # ground beyond this is within a couple of pixels of the horizon
MARKING_FAR_M = 100.0  # a 14 cm line is under half a pixel wide beyond this at 640 px
OBJECT_FAR_M = 150.0
BEHIND_M = 15.0  # a road user centred this far behind the camera cannot reach into the view (a bus is 12 m)
PERSON_FAR_M = 80.0  # a person is under 7 px tall beyond this at 640 px: not drawn (three boxes each)
WET_DARKEN = 0.35  # a wet road is this much darker...
WET_SHEEN = 0.06  # ...and mirrors this much of the sky
LIGHT_SCALE = 60.0  # headlight gain stored as uint8 gain * LIGHT_SCALE
SHIFT = 2
SCALE = 1 << SHIFT


@dataclass
class Frame:
    image: np.ndarray  # H x W x 3 uint8 BGR
    labels: np.ndarray | None  # H x W uint8, ids from cosim.labels


@dataclass
class _Layer:
    colour: tuple
    label: int
    aa: bool = False
    convex: bool = False  # every polygon is convex (marking quads): the faster fill applies


def _lane_polys(scene: StaticScene):
    nm = scene.netmap
    road, side = [], []
    for ln in nm.lanes.values():
        if ln.function == "crossing":
            continue
        poly = nm.lane_polygon(ln.id)
        (road if ln.allows_car else side).append(poly)
    for j in nm.junctions.values():
        if len(j.shape) >= 3:
            road.append(j.shape)
    return road, side


def _quad_along(p0, p1, half_width) -> np.ndarray:
    d = np.asarray(p1) - np.asarray(p0)
    n = np.array([-d[1], d[0]]) / max(np.hypot(*d), 1e-9) * half_width
    return np.array([p0 + n, p1 + n, p1 - n, p0 - n])


def _dashes(line: np.ndarray, on: float, off: float, half_width: float) -> list[np.ndarray]:
    total = geo.cumulative_length(line)[-1]
    out = []
    s = off / 2
    while s < total:
        pts, _ = geo.interpolate(line, [s, min(s + on, total)])
        out.append(_quad_along(pts[0], pts[1], half_width))
        s += on + off
    return out


def _solid(line: np.ndarray, half_width: float) -> list[np.ndarray]:
    return [_quad_along(a, b, half_width) for a, b in zip(line[:-1], line[1:]) if np.hypot(*(b - a)) > 1e-3]


def _markings(scene: StaticScene):
    nm = scene.netmap
    white, yellow, zebra = [], [], []
    for eid, lane_ids in nm.edges_lanes.items():
        if eid.startswith(":"):
            continue
        car = [l for l in lane_ids if nm.lanes[l].allows_car]
        if not car:
            continue
        idx = sorted(car, key=lambda l: nm.lanes[l].index)
        k_out = nm.kerb_sign  # lane 0's outer edge is the kerb; higher indices lie the other way
        for k, lid in enumerate(idx):
            ln = nm.lanes[lid]
            inner = geo.offset(ln.shape, -k_out * (ln.width_m / 2 - 0.1))
            if k + 1 < len(idx):
                white += _dashes(inner, 3.0, 6.0, 0.07)
            else:
                white += _solid(inner, 0.07)
            if k == 0:
                white += _solid(geo.offset(ln.shape, k_out * (ln.width_m / 2 - 0.1)), 0.07)
    for ln in nm.lanes.values():
        if ln.function == "crossing":  # zebra stripes across the crossing's direction of travel
            total = geo.cumulative_length(ln.shape)[-1]
            s = 0.5
            while s < total - 0.3:
                pts, h = geo.interpolate(ln.shape, [s, s + 0.5])
                zebra.append(_quad_along(pts[0], pts[1], ln.width_m / 2 - 0.2))
                s += 1.0
    for pa in nm.parking_areas.values():
        lots = nm.parking_lots(pa)
        lot_len = (pa.end_m - pa.start_m) / max(pa.capacity, 1)
        for c, h in lots:
            corners = geo.box_corners(c[0], c[1], h, lot_len, pa.width_m)
            white += _solid(np.vstack([corners, corners[:1]]), 0.06)
    for bs in nm.bus_stops.values():
        poly = nm.bus_stop_polygon(bs)
        yellow += _solid(np.vstack([poly, poly[:1]]), 0.12)
    return white, yellow, zebra


class RenderCache:
    """What every Renderer of one scene shares: the look-independent ground geometry (road,
    markings, bays, packed for culling) and the background of each (look, camera). Built on first
    use and kept with the town's assets, so an episode's renderer costs almost nothing to make:
    the geometry was 0.12 s and the background 0.05 s of each episode's start on the grid. (The
    solid objects are the scene's own: `StaticScene.solids`.)"""

    def __init__(self, scene: StaticScene):
        self.scene = scene
        self._packs: dict | None = None
        self._backgrounds: dict = {}
        self._static: StaticBoxes | None = None

    def static_boxes(self) -> "StaticBoxes":
        """The scene's solids with their corners, computed once."""
        if self._static is None:
            self._static = StaticBoxes.of(self.scene.solids())
        return self._static

    def packs(self) -> dict:
        if self._packs is None:
            road, side = _lane_polys(self.scene)
            white, yellow, zebra = _markings(self.scene)
            nm = self.scene.netmap
            kerbs = [q for line in self.scene.street().kerbs for q in _solid(line, KERB_HALF_WIDTH_M)]
            self._packs = {"side": _pack(side), "road": _pack(road), "kerb": _pack(kerbs, MARKING_FAR_M),
                           "bays": _pack([nm.parking_polygon(pa) for pa in nm.parking_areas.values()]),
                           "stops": _pack([nm.bus_stop_polygon(bs) for bs in nm.bus_stops.values()]),
                           "white": _pack(white, MARKING_FAR_M), "yellow": _pack(yellow, MARKING_FAR_M),
                           "zebra": _pack(zebra, MARKING_FAR_M)}
        return self._packs

    def background(self, look: Look, cam: CameraModel) -> tuple:
        """`background(look, cam)`, computed once per look and camera."""
        key = (look, cam.width_px, cam.height_px, cam.K.tobytes(), cam.T_cam_from_ego.tobytes())
        if key not in self._backgrounds:
            self._backgrounds[key] = background(look, cam)
        return self._backgrounds[key]


def _pack(polys: list, far_m: float = FAR_M) -> dict:
    polys = [np.asarray(p, float) for p in polys if len(p) >= 3]
    if polys:
        verts = np.vstack(polys)
        offs = np.cumsum([0] + [len(p) for p in polys])
        centres = np.array([p.mean(0) for p in polys])
        radii = np.array([np.max(np.hypot(*(p - p.mean(0)).T)) for p in polys])
    else:
        verts, offs, centres, radii = np.zeros((0, 2)), np.zeros(1, int), np.zeros((0, 2)), np.zeros(0)
    lens = np.diff(offs)
    return {"verts": np.column_stack([verts, np.zeros(len(verts))]), "offs": offs,
            "lens": lens, "poly_of": np.repeat(np.arange(len(lens)), lens), "centres": centres, "radii": radii,
            "far": far_m}


def background(lk: Look, cam: CameraModel) -> tuple:
    """What the ground and sky look like from `cam` in look `lk`, before anything is drawn on them:
    (image, labels, fog (keep, add) or None, headlight gain x LIGHT_SCALE or None), per pixel."""
    H, W = cam.height_px, cam.width_px
    vv, uu = np.mgrid[0:H, 0:W]
    ground = cam.pixel_to_ground(np.column_stack([uu.ravel() + 0.5, vv.ravel() + 0.5]))
    dist = np.hypot(ground[:, 0], ground[:, 1]).reshape(H, W)
    is_ground = np.isfinite(dist) & (dist < FAR_M * 4)
    t_sky = np.clip(vv / max(H * 0.5, 1), 0, 1)[..., None]
    sky = np.array(lk.sky_top) * (1 - t_sky) + np.array(lk.sky_horizon) * t_sky
    g_t = np.clip(np.where(is_ground, dist, 1e9) / 150.0, 0, 1)[..., None]
    gr = np.array(lk.ground_near) * (1 - g_t) + np.array(lk.ground_far) * g_t
    bg = np.where(is_ground[..., None], gr * np.array(lk.tint), sky)
    labels = np.where(is_ground, L.GROUND, L.SKY).astype(np.uint8)
    fog_w = None
    if lk.fog_m > 0:
        d = np.where(is_ground, dist, np.inf)
        w = fog_weight(d, lk.fog_m)[..., None]
        bg = bg * (1 - w) + np.array(lk.fog_colour) * w
        keep = np.repeat(np.round((1 - w) * 255), 3, axis=2).astype(np.uint8)
        add = np.round(np.array(lk.fog_colour) * w).astype(np.uint8)
        fog_w = (keep, add)
    light = None
    if lk.headlights:
        g = ground.reshape(H, W, 2)
        beam = np.where(is_ground, headlight_beam(g[..., 0], g[..., 1]), 0.0)
        light = np.repeat(np.round((1.0 + GROUND_GAIN * beam) * LIGHT_SCALE)[..., None], 3, axis=2).astype(np.uint8)
    return np.clip(bg, 0, 255).astype(np.uint8), labels, fog_w, light


class Renderer:
    def __init__(self, scene: StaticScene, camera: CameraModel, look: str | Look = "day", seed: int = 0,
                 cache: RenderCache | None = None):
        """`look`: a look's name (cosim.looks) or a Look; `cache`: the town's shared RenderCache (a
        private one if not given)."""
        self.scene = scene
        self.cam = camera
        self.look: Look = look if isinstance(look, Look) else get_look(look)
        self.seed = seed
        lk = self.look
        cache = cache if cache is not None and cache.scene is scene else RenderCache(scene)
        packs = cache.packs()
        road_c = np.array(lk.road)
        self._layers = [
            (_Layer(self._surface(tuple(road_c * 1.35), paved=True), L.SIDEWALK), packs["side"]),
            (_Layer(self._surface(lk.road, paved=True), L.ROAD), packs["road"]),
            (_Layer(self._surface(tuple(road_c * 1.9), paved=True), L.KERB, convex=True), packs["kerb"]),
            (_Layer(self._surface(tuple(road_c * 0.8), paved=True), L.PARKING), packs["bays"]),
            (_Layer(self._surface(tuple(road_c * 0.92 + np.array([0, 8, 14])), paved=True), L.BUS_STOP),
             packs["stops"]),
            (_Layer(self._surface((235, 235, 235)), L.MARKING, aa=True, convex=True), packs["white"]),
            (_Layer(self._surface((30, 200, 235)), L.MARKING, aa=True, convex=True), packs["yellow"]),
            (_Layer(self._surface((240, 240, 240)), L.CROSSING, aa=True, convex=True), packs["zebra"]),
        ]
        self._static = cache.static_boxes()
        self._background, self._bg_labels, self._fog_w, self._light = cache.background(self.look, camera)

    # -- setup ----------------------------------------------------------------------------
    def _surface(self, colour, paved: bool = False) -> tuple:
        """A ground layer's colour in this look; paved ground, wet, is darker and mirrors the sky."""
        lk = self.look
        c = np.array(colour, float) * (lk.ambient + 0.5 * lk.diffuse) / 0.925 * np.array(lk.tint)
        if paved and lk.wet > 0:
            c = c * (1 - WET_DARKEN * lk.wet) + np.array(lk.sky_horizon) * (WET_SHEEN * lk.wet)
        return tuple(float(x) for x in np.clip(c, 0, 255))

    # -- projection -----------------------------------------------------------------------
    def _world_to_cam(self, pose):
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        Rz_T = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        Rc, tc = self.cam.T_cam_from_ego[:3, :3], self.cam.T_cam_from_ego[:3, 3]
        M = Rc @ Rz_T
        t = tc - M @ np.array([x, y, 0.0])
        cam_pos = -M.T @ t
        return M, t, cam_pos

    def _to_px(self, pc: np.ndarray) -> np.ndarray:
        K = self.cam.K
        uv = pc[:, :2] / pc[:, 2:3] * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]
        return np.round(np.clip(uv, -1e5, 1e5) * SCALE).astype(np.int32)

    def _project_polys(self, packed: dict, M, t, cam_xy) -> list[np.ndarray]:
        if len(packed["centres"]) == 0:
            return []
        c, r = packed["centres"], packed["radii"]
        near = np.hypot(*(c - cam_xy).T) - r < packed["far"]
        # and inside the view: a ground polygon lies within its circle, and a ground point r away moves
        # at most r in camera x and z, so these tests drop only polygons no pixel of the frame shows
        K, W = self.cam.K, self.cam.width_px
        zc = c @ M[2, :2] + t[2]
        xc = c @ M[0, :2] + t[0]
        near &= (zc + r >= NEAR_M) & (np.abs(xc) - r <= max(K[0, 2], W - K[0, 2]) / K[0, 0] * (zc + r))
        if not near.any():
            return []
        # only the vertices of polygons within range are projected: a city net's layer holds tens of
        # thousands of them, a few hundred of which the camera can see
        keep = np.flatnonzero(near)
        P = packed["verts"][near[packed["poly_of"]]] @ M.T + t
        offs = np.concatenate([[0], np.cumsum(packed["lens"][keep])])
        near = np.ones(len(keep), bool)
        z = P[:, 2]
        zmin = np.minimum.reduceat(z, offs[:-1])
        zmax = np.maximum.reduceat(z, offs[:-1])
        zz = np.maximum(z, NEAR_M)[:, None]
        px = np.round(np.clip(P[:, :2] / zz * (K[0, 0], K[1, 1]) + K[:2, 2], -1e5, 1e5) * SCALE).astype(np.int32)
        out = [px[offs[i]:offs[i + 1]] for i in np.flatnonzero(near & (zmin >= NEAR_M))]
        for i in np.flatnonzero(near & (zmin < NEAR_M) & (zmax >= NEAR_M)):
            c = clip_near(P[offs[i]:offs[i + 1]])
            if len(c) >= 3:
                out.append(self._to_px(c))
        return out

    def project_ground_polygon(self, pose, poly_world: np.ndarray) -> np.ndarray | None:
        """Pixel polygon (int32, shifted by SHIFT bits) of a ground polygon, or None if unseen."""
        M, t, _ = self._world_to_cam(pose)
        P = np.column_stack([poly_world, np.zeros(len(poly_world))]) @ M.T + t
        if P[:, 2].max() < NEAR_M:
            return None
        c = P if P[:, 2].min() >= NEAR_M else clip_near(P)
        return self._to_px(c) if len(c) >= 3 else None

    def goal_mask(self, pose, region_world: np.ndarray) -> np.ndarray:
        mask = np.zeros((self.cam.height_px, self.cam.width_px), np.uint8)
        px = self.project_ground_polygon(pose, region_world)
        if px is not None:
            cv2.fillPoly(mask, [px], 255, cv2.LINE_8, shift=SHIFT)
        return mask

    # -- drawing --------------------------------------------------------------------------
    def render(self, pose, vehicles=(), tl_states: dict | None = None, frame_index: int = 0,
               with_labels: bool = True) -> Frame:
        """Draw the view from the ego at `pose` = (x, y, yaw) of its rear axle."""
        img = self._background.copy()
        lab = self._bg_labels.copy() if with_labels else None
        M, t, cam_pos = self._world_to_cam(pose)
        cam_xy = cam_pos[:2]
        for layer, packed in self._layers:
            polys = self._project_polys(packed, M, t, cam_xy)
            # one fill per polygon: a multi-polygon fillPoly uses the even-odd rule, so the
            # overlapping lanes of a junction would cancel each other out
            line = cv2.LINE_AA if layer.aa else cv2.LINE_8
            for poly in polys:
                if layer.convex:
                    cv2.fillConvexPoly(img, poly, layer.colour, line, shift=SHIFT)
                    if lab is not None:
                        cv2.fillConvexPoly(lab, poly, layer.label, cv2.LINE_8, shift=SHIFT)
                else:
                    cv2.fillPoly(img, [poly], layer.colour, line, shift=SHIFT)
                    if lab is not None:
                        cv2.fillPoly(lab, [poly], layer.label, cv2.LINE_8, shift=SHIFT)
        if self._light is not None:
            img = cv2.multiply(img, self._light, scale=1.0 / LIGHT_SCALE)
        if self._fog_w is not None:
            keep, add = self._fog_w
            img = cv2.add(cv2.multiply(img, keep, scale=1.0 / 255), add)
        self._draw_objects(img, lab, pose, M, t, cam_pos, vehicles, tl_states or {})
        if self.look.rain:
            self._rain(img, frame_index)
        return Frame(img, lab)

    def _draw_objects(self, img, lab, pose, M, t, cam_pos, vehicles, tl_states) -> None:
        """The town's solids within range and the road users, sorted far to near and drawn as one batch."""
        cam_xy = cam_pos[:2]
        fx, fy = math.cos(pose[2]), math.sin(pose[2])
        st = self._static
        rel = st.centres - cam_xy
        d = np.hypot(rel[:, 0], rel[:, 1])
        # within range and inside the view: an object lies within its circle (as a ground polygon does
        # in _project_polys) and below its top, so these tests drop only objects no pixel shows
        K, W = self.cam.K, self.cam.width_px
        zc = st.centres @ M[2, :2] + t[2]
        xc = st.centres @ M[0, :2] + t[0]
        r = st.reach
        rz, rx = r + st.top * abs(M[2, 2]), r + st.top * abs(M[0, 2])  # a tall thing seen by a tilted camera
        groups = np.flatnonzero((d - r < OBJECT_FAR_M) & (zc + rz >= NEAR_M)
                                & (np.abs(xc) - rx <= max(K[0, 2], W - K[0, 2]) / K[0, 0] * (zc + rz)))
        keys = list(np.where(st.by_far_side[groups], d[groups] + st.reach[groups], d[groups]))
        starts, lens = list(st.starts[groups]), list(np.diff(st.starts)[groups])
        users: list = []
        n_static = len(st.batch)
        for v in vehicles:
            dx, dy = v.x_m - cam_xy[0], v.y_m - cam_xy[1]
            if dx * fx + dy * fy < -BEHIND_M:
                continue  # wholly behind the camera: culled anyway, after its boxes were built
            dist = math.hypot(dx, dy)
            if dist < (PERSON_FAR_M if v.cls == "pedestrian" else OBJECT_FAR_M):
                parts = vehicle_boxes(v, sum(map(ord, v.id)), self.look.lamps)
                keys.append(dist)
                starts.append(n_static + len(users))
                lens.append(len(parts))
                users += parts
        if not keys:
            return
        order = np.argsort(-np.asarray(keys), kind="stable")
        starts, lens, keys = np.asarray(starts)[order], np.asarray(lens)[order], np.asarray(keys)[order]
        # each entry's boxes, in the sorted order: start + 0..len-1
        first = np.repeat(np.cumsum(lens) - lens, lens)
        pick = np.repeat(starts, lens) + np.arange(lens.sum()) - first
        town = pick < n_static
        # the town's boxes in view and the road users', then put in the sorted order
        batch = st.batch.take(pick[town])
        hidden = st.unlit(tl_states)[pick[town]]
        if users:
            batch = BoxBatch.concat([batch, BoxBatch.of(users)])
            hidden = np.concatenate([hidden, np.zeros(len(users), bool)])
            perm = np.empty(len(pick), int)
            perm[town] = np.arange(town.sum())
            perm[~town] = town.sum() + pick[~town] - n_static
            batch, hidden = batch.take(perm), hidden[perm]
        draw_batch(img, lab, batch, np.repeat(keys, lens), hidden, M, t, cam_pos, pose,
                   self.cam.K, self.cam.width_px, self.look, SHIFT)

    def _rain(self, img, frame_index: int) -> None:
        rng = np.random.default_rng([self.seed, frame_index])
        H, W = img.shape[:2]
        n = int(W * H / 2500)
        x0 = rng.integers(0, W, n)
        y0 = rng.integers(0, H, n)
        ln = rng.integers(H // 40, H // 15, n)
        overlay = img.copy()
        for x, y, l in zip(x0, y0, ln):
            cv2.line(overlay, (int(x), int(y)), (int(x - l * 0.15), int(y + l)), (200, 200, 205), 1, cv2.LINE_AA)
        cv2.addWeighted(overlay, 0.55, img, 0.45, 0, dst=img)
