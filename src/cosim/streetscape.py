"""What lines a town's streets: buildings set back from the road, trees and lamp posts on the
verges, kerbs at the road's edge. Derived from the net alone and seeded by its edge ids, so a
town looks the same in every episode and every process.

Buildings are placed along each urban street (at most `URBAN_MAX_SPEED_MPS`: the highway and the
fast roads of a city net are not lined), on both sides, and kept only where their footprint stays
`setback_m` clear of every lane, junction and landmark (a raster of the net's ground, with a
distance transform); a net that brings its own building outlines (`import-osm`'s polyconvert
output) has those extruded instead.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import cv2
import numpy as np

from cosim import labels as L
from cosim.solids import Box
from lego_protocol import geometry as geo

URBAN_MAX_SPEED_MPS = 14.0  # 50 km/h, the urban limit: a 60 km/h bridge or ring road is not lined
CELL_M = 0.5
MAX_CELLS = 16_000_000  # a town of 2 km x 2 km at 0.5 m; larger nets get coarser cells
KERB_HALF_WIDTH_M = 0.12
JUNCTION_CLEAR_M = 6.0  # no building this near a junction, no tree or lamp this near a street's ends: corners stay open
UNMODELLED_SIDEWALK_M = 2.5  # a street side without a sidewalk lane keeps room for the one the net leaves out
BAY_CLEAR_M = 8.0  # no tree or lamp post this near either end of a parking bay or bus stop

FACADES = [(170, 200, 220), (90, 110, 170), (200, 200, 200), (150, 170, 190), (120, 150, 200), (175, 175, 160),
           (110, 120, 140), (200, 215, 230)]  # BGR: sand, brick, white, stone, ochre, grey-green, slate, cream
TREE_GREENS = [(50, 110, 50), (40, 95, 60), (60, 125, 70), (45, 100, 45)]


@dataclass(frozen=True)
class StreetStyle:
    """How a town's streets are lined (lengths in metres)."""

    name: str
    setback_m: float  # from the nearest lane, sidewalk or junction to a building's face
    frontage_m: tuple[float, float]  # a building's length along the street
    depth_m: tuple[float, float]
    height_m: tuple[float, float]
    gap_m: tuple[float, float]  # between neighbouring buildings
    tree_every_m: float  # 0: no trees
    lamp_every_m: float  # 0: no lamp posts


STYLES = {
    "city": StreetStyle("city", 2.0, (12.0, 26.0), (10.0, 16.0), (9.0, 24.0), (0.5, 2.0), 18.0, 30.0),
    "suburb": StreetStyle("suburb", 5.0, (9.0, 13.0), (8.0, 11.0), (5.0, 8.0), (5.0, 10.0), 14.0, 35.0),
    "village": StreetStyle("village", 3.5, (8.0, 14.0), (7.0, 10.0), (4.5, 7.5), (4.0, 12.0), 11.0, 45.0),
    "none": StreetStyle("none", 0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0, 0.0),
}


def get_style(name: str) -> StreetStyle:
    if name not in STYLES:
        raise ValueError(f"unknown street style {name!r}; use one of {', '.join(STYLES)}")
    return STYLES[name]


class _Ground:
    """A raster of the net's ground: what cars drive on (car lanes, junctions), what people walk on
    (sidewalks, crossings, walking areas), what is taken (landmarks, what has been placed), and
    each cell's distance in metres to the nearest of the first and of either."""

    def __init__(self, nm, landmarks):
        pts = np.vstack([ln.shape for ln in nm.lanes.values()] + [np.zeros((0, 2))])
        self.lo = pts.min(0) - 40.0
        span = pts.max(0) + 40.0 - self.lo
        self.cell = max(CELL_M, math.sqrt(span[0] * span[1] / MAX_CELLS))
        self.shape = (int(span[1] / self.cell) + 1, int(span[0] / self.cell) + 1)
        car = np.zeros(self.shape, np.uint8)
        walk = np.zeros(self.shape, np.uint8)
        junction = np.zeros(self.shape, np.uint8)
        for ln in nm.lanes.values():
            if len(ln.shape) < 2:
                continue
            poly = [self._px(nm.lane_polygon(ln.id))]
            # "car": every lane something drives on (a bus or bike lane too)
            driven = ln.function in ("normal", "internal") and not ln.is_sidewalk
            cv2.fillPoly(car if driven else walk, poly, 1)
            if ln.function in ("internal", "crossing", "walkingarea"):
                cv2.fillPoly(junction, poly, 1)  # a junction's own lanes, where its shape may not reach
        for j in nm.junctions.values():
            if len(j.shape) >= 3:
                cv2.fillPoly(car, [self._px(j.shape)], 1)
                cv2.fillPoly(junction, [self._px(j.shape)], 1)
        self.dist_junction_m = cv2.distanceTransform(1 - junction, cv2.DIST_L2, 5) * self.cell
        self.dist_car_m = cv2.distanceTransform(1 - car, cv2.DIST_L2, 5) * self.cell
        self.dist_any_m = cv2.distanceTransform(1 - (car | walk), cv2.DIST_L2, 5) * self.cell
        self.taken = np.zeros(self.shape, np.uint8)
        for lm in landmarks:
            if len(lm.footprint) < 3:
                continue
            foot = lm.footprint
            if lm.kind in ("parking_area", "bus_stop"):  # room to swing in and out: BAY_CLEAR_M before and after
                (cx, cy), (w, h), ang = cv2.minAreaRect(np.asarray(foot, np.float32))
                w, h = (w + 2 * BAY_CLEAR_M, h) if w >= h else (w, h + 2 * BAY_CLEAR_M)
                foot = cv2.boxPoints(((cx, cy), (w, h), ang))
            cv2.fillPoly(self.taken, [self._px(foot)], 1)
        grow = 2 * int(round(2.5 / self.cell)) + 1  # landmarks keep 2.5 m to themselves (a shelter, a bay's kerb)
        self.taken = cv2.dilate(self.taken, np.ones((grow, grow), np.uint8))

    def _px(self, poly) -> np.ndarray:
        return np.round((np.asarray(poly) - self.lo) / self.cell).astype(np.int32)

    def fits(self, poly, clear_any_m: float = 0.0, clear_car_m: float = 0.0, clear_junction_m: float = 0.0) -> bool:
        """Is every cell of `poly` off the car lanes, at least `clear_any_m` from any lane or junction,
        `clear_car_m` from a car's, `clear_junction_m` from a junction, and not taken? (The rasters cover every cell a lane touches, so
        the distances are short by up to a cell: that much slack.)"""
        px = self._px(poly)
        x0, y0 = px.min(0)
        x1, y1 = px.max(0) + 1
        if x0 < 0 or y0 < 0 or x1 > self.shape[1] or y1 > self.shape[0]:
            return False
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, px - (x0, y0), 1)
        inside = mask.astype(bool)
        win = np.s_[y0:y1, x0:x1]
        return bool((self.dist_any_m[win][inside] >= max(clear_any_m - self.cell, 0.0)).all()
                    and (self.dist_car_m[win][inside] >= max(clear_car_m - self.cell, 1e-3)).all()
                    and (self.dist_junction_m[win][inside] >= clear_junction_m - self.cell).all()
                    and not self.taken[win][inside].any())

    def take(self, poly, margin_m: float = 0.0) -> None:
        px = self._px(poly)
        cv2.fillConvexPoly(self.taken, px, 1)
        if margin_m > 0:  # a ring around it, so the next thing keeps its distance
            cv2.polylines(self.taken, [px], True, 1, max(1, int(round(2 * margin_m / self.cell))))


@dataclass(frozen=True)
class _Side:
    """One side of an urban street: its outer boundary (the outermost lane's edge, a sidewalk's if it
    has one), the carriageway's edge on that side (the kerb), and which way is out (+1 left of travel)."""

    edge_id: str
    outer: np.ndarray
    kerb: np.ndarray
    out: float
    has_sidewalk: bool


def _street_sides(nm) -> list[_Side]:
    out = []
    k = nm.kerb_sign
    for eid in sorted(nm.edges_lanes):
        if eid.startswith(":"):
            continue
        lanes = sorted((nm.lanes[l] for l in nm.edges_lanes[eid] if nm.lanes[l].function == "normal"),
                       key=lambda ln: ln.index)
        car = [ln for ln in lanes if ln.allows_car]
        if not car or max(ln.speed_mps for ln in car) > URBAN_MAX_SPEED_MPS:
            continue
        road = [ln for ln in lanes if not ln.is_sidewalk]  # the carriageway: car, bus and bike lanes
        # the kerb side: lane 0 (a sidewalk if there is one); the far side: the highest index
        out.append(_Side(eid, geo.offset(lanes[0].shape, k * lanes[0].width_m / 2),
                         geo.offset(road[0].shape, k * road[0].width_m / 2), k, lanes[0].is_sidewalk))
        out.append(_Side(eid, geo.offset(lanes[-1].shape, -k * lanes[-1].width_m / 2),
                         geo.offset(road[-1].shape, -k * road[-1].width_m / 2), -k, lanes[-1].is_sidewalk))
    return out


def _normal(heading: float, side: float) -> np.ndarray:
    return side * np.array([-math.sin(heading), math.cos(heading)])


def _buildings(sides: list[_Side], ground: _Ground, style: StreetStyle, rng) -> list[list[Box]]:
    out = []
    for sd in sides:
        line = sd.outer
        total = geo.cumulative_length(line)[-1]
        s = float(rng.uniform(0.0, style.gap_m[1] + 2.0))
        while s < total - 4.0:
            front = float(rng.uniform(*style.frontage_m))
            depth = float(rng.uniform(*style.depth_m))
            height = float(rng.uniform(*style.height_m))
            colour = FACADES[int(rng.integers(len(FACADES)))]
            end = min(s + front, total)
            pts, _ = geo.interpolate(line, [s, end])
            d = pts[1] - pts[0]
            length = float(np.hypot(*d))
            if length >= 4.0:
                yaw = math.atan2(d[1], d[0])
                setback = style.setback_m + (0.0 if sd.has_sidewalk else UNMODELLED_SIDEWALK_M)
                centre = (pts[0] + pts[1]) / 2 + _normal(yaw, sd.out) * (setback + depth / 2)
                foot = geo.box_corners(centre[0], centre[1], yaw, length, depth)
                if ground.fits(foot, clear_any_m=setback, clear_junction_m=JUNCTION_CLEAR_M):
                    ground.take(foot, 0.5)
                    out.append([Box(centre, 0.0, yaw, length, depth, height, colour, L.BUILDING)])
            s = end + float(rng.uniform(*style.gap_m))
    return out




def _along(sd: _Side, every_m: float, rng):
    """(point on the kerb line, heading) every `every_m` along a street side, short of its ends."""
    total = geo.cumulative_length(sd.kerb)[-1]
    ss = np.arange(JUNCTION_CLEAR_M + float(rng.uniform(0.0, 1.0)) * every_m, total - JUNCTION_CLEAR_M, every_m)
    if not len(ss):
        return []
    pts, hs = geo.interpolate(sd.kerb, ss)
    return [(p, float(h)) for p, h in zip(pts, hs)]


def _verges(sides: list[_Side], ground: _Ground, style: StreetStyle, rng) -> list[list[Box]]:
    """Lamp posts at the kerb with an arm over the road, trees a little further out (on a sidewalk
    near its kerb, or on the verge)."""
    out = []
    for sd in sides:
        if style.lamp_every_m > 0:
            for p, h in _along(sd, style.lamp_every_m, rng):
                n = _normal(h, sd.out)
                p = p + n * (1.0 if sd.has_sidewalk else 1.5)
                foot = geo.box_corners(p[0], p[1], h, 0.3, 0.3)
                if ground.fits(foot, clear_car_m=0.8):
                    ground.take(foot, 0.3)
                    # a pole, and an arm over the road with the lamp under its end
                    out.append([Box(p, 0.0, h, 0.16, 0.16, 6.0, (70, 70, 75), L.POLE),
                                Box(p - n * 0.75, 5.85, h + math.pi / 2, 1.5, 0.3, 0.15, (190, 235, 250), L.POLE,
                                    glow="lamps")])
        if style.tree_every_m > 0:
            for p, h in _along(sd, style.tree_every_m, rng):
                p = p + _normal(h, sd.out) * (1.5 if sd.has_sidewalk else 2.5)
                crown = float(rng.uniform(2.4, 4.0))
                trunk = float(rng.uniform(1.9, 2.8))
                foot = geo.box_corners(p[0], p[1], h, 0.5, 0.5)
                if ground.fits(foot, clear_car_m=1.2) and ground.fits(geo.box_corners(p[0], p[1], h, crown, crown)):
                    ground.take(foot, 0.8)
                    green = TREE_GREENS[int(rng.integers(len(TREE_GREENS)))]
                    out.append([Box(p, 0.0, h, 0.3, 0.3, trunk + 0.3, (40, 60, 90), L.TREE),
                                Box(p, trunk, h + 0.4, crown, crown, crown * 0.9, green, L.TREE)])
    return out


def _kerbs(sides: list[_Side], ground: _Ground) -> list[np.ndarray]:
    """Where a kerb runs: the carriageway's edge on each side of an urban street, unless the other
    direction's lanes lie right beyond it (a two-way street's middle)."""
    out = []
    for sd in sides:
        total = geo.cumulative_length(sd.kerb)[-1]
        if total < 1.0:
            continue
        (p,), (h,) = geo.interpolate(sd.kerb, [total / 2])
        q = np.round((p + _normal(float(h), sd.out) * 0.8 - ground.lo) / ground.cell).astype(int)
        inside = 0 <= q[1] < ground.shape[0] and 0 <= q[0] < ground.shape[1]
        if not inside or ground.dist_car_m[q[1], q[0]] > 0:  # the kerbstone's middle, just outside the lane
            out.append(geo.offset(sd.kerb, sd.out * KERB_HALF_WIDTH_M))
    return out


@dataclass
class Streetscape:
    """A town's street furniture: `solids` (groups of boxes: buildings, trees, lamp posts) and
    `kerbs` (ground lines along the road's edges)."""

    solids: list
    kerbs: list


def streetscape(scene, style: str, building_outlines=()) -> Streetscape:
    """The buildings, trees, lamp posts and kerbs of a town (a StaticScene) in `style` (STYLES),
    seeded by nothing but the net's edge ids: the same town gives the same streets.
    `building_outlines`: the net's own building polygons (OSM), extruded instead of generated ones."""
    st = get_style(style)
    nm = scene.netmap
    if st.name == "none" or not nm.lanes:
        return Streetscape([], [])
    rng = np.random.default_rng(zlib.crc32(",".join(sorted(nm.edges_lanes)[:200]).encode()))
    ground = _Ground(nm, scene.landmarks)
    sides = _street_sides(nm)
    if building_outlines:
        out = _extruded(building_outlines, ground, rng)
    else:
        out = _buildings(sides, ground, st, rng)
    return Streetscape(out + _verges(sides, ground, st, rng), _kerbs(sides, ground))


def _extruded(outlines, ground: _Ground, rng) -> list[list[Box]]:
    """A building per outline, as its minimum-area rectangle (the renderer draws boxes), kept if it
    is clear of the road."""
    out = []
    for poly in outlines:
        poly = np.asarray(poly, np.float32)
        if len(poly) < 3:
            continue
        (cx, cy), (w, h), ang = cv2.minAreaRect(poly)
        if w * h < 12.0:
            continue
        yaw = math.radians(ang)
        foot = geo.box_corners(cx, cy, yaw, w, h)
        if not ground.fits(foot, clear_any_m=0.5):
            continue
        ground.take(foot, 0.5)  # the trees and lamp posts placed after keep off it
        height = float(rng.uniform(7.0, 20.0))
        colour = FACADES[int(rng.integers(len(FACADES)))]
        out.append([Box(np.array([cx, cy]), 0.0, yaw, float(w), float(h), height, colour, L.BUILDING)])
    return out
