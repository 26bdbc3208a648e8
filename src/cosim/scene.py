"""Static 3D scene of a town: landmark footprints and sizes, and its solid objects (shelters,
masts, pumps, kiosks: `cosim.solids`; buildings, trees, lamp posts: `cosim.streetscape`),
derived once from the `NetMap`.

Shared by the world (landmarks in the Snapshot, the static collision test), the renderer and the
annotator, so all three agree on where a cafe stands and what of it a car can hit.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.solids import DEFAULT_POI_SIZE, POI_SIZES, Box, footprints, town_solids
from cosim.streetscape import Streetscape, streetscape
from lego_protocol import geometry as geo
from sumo_scenarios.netmap import NetMap


@dataclass
class LandmarkGeom:
    id: str
    kind: str  # bus_stop, parking_area, or the POI type
    centre: np.ndarray  # (2,) world
    yaw_rad: float
    footprint: np.ndarray  # (N, 2) world polygon
    height_m: float
    lane_id: str = ""  # the lane it belongs to (bus stops, parking areas)


@dataclass
class StaticScene:
    netmap: NetMap
    landmarks: list[LandmarkGeom]
    centres: np.ndarray  # (M, 2) landmark centres, for range queries
    style: str = "city"  # how the streets are lined (cosim.streetscape.STYLES)
    building_outlines: tuple = ()  # the net's own building polygons (OSM), used instead of generated ones
    _solids: list | None = field(default=None, init=False, repr=False)
    _street: Streetscape | None = field(default=None, init=False, repr=False)
    _obstacles: tuple | None = field(default=None, init=False, repr=False)

    def street(self) -> Streetscape:
        """The buildings, trees, lamp posts and kerbs (built on first use, then kept)."""
        if self._street is None:
            self._street = streetscape(self, self.style, self.building_outlines)
        return self._street

    def solids(self) -> list[list[Box]]:
        """The town's solid objects, groups of boxes (built on first use, then kept)."""
        if self._solids is None:
            self._solids = town_solids(self) + self.street().solids
        return self._solids

    def obstacles(self) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
        """(names, ground footprints (M, 4, 2), centres (M, 2), radii (M,)) of what a car can hit of
        the solids: the parts standing on the ground (a gas station's canopy is driven under; its
        pillars are not; a tree's trunk is hit, its crown is not)."""
        if self._obstacles is None:
            names, corners = footprints(self.solids())
            centres = corners.mean(1) if len(corners) else np.zeros((0, 2))
            radii = np.hypot(*(corners - centres[:, None]).transpose(2, 0, 1)).max(1) if len(corners) else np.zeros(0)
            self._obstacles = (names, corners, centres, radii)
        return self._obstacles

    def landmarks_near(self, xy, radius_m: float) -> list[LandmarkGeom]:
        if not self.landmarks:
            return []
        d = np.hypot(*(self.centres - np.asarray(xy)).T)
        return [self.landmarks[i] for i in np.flatnonzero(d <= radius_m)]

    def by_id(self, lid: str) -> LandmarkGeom:
        for lm in self.landmarks:
            if lm.id == lid:
                return lm
        raise KeyError(lid)


def nearest_lane_heading(nm: NetMap, xy) -> tuple[str, float, float]:
    """(lane id, heading, signed lateral offset) of the car lane nearest to a point."""
    best = (None, 0.0, 0.0, np.inf)
    for ln in nm.lanes.values():
        if ln.function != "normal" or not ln.allows_car:
            continue
        lo, hi = ln.shape.min(0) - 40, ln.shape.max(0) + 40
        if not (lo[0] <= xy[0] <= hi[0] and lo[1] <= xy[1] <= hi[1]):
            continue
        s, d = geo.project(ln.shape, [xy])
        if 0 <= s[0] <= ln.length_m and abs(d[0]) < best[3]:
            _, h = geo.interpolate(ln.shape, s)
            best = (ln.id, float(h[0]), float(d[0]), abs(d[0]))
    return best[0], best[1], best[2]


def build_scene(nm: NetMap, style: str = "city", building_outlines=()) -> StaticScene:
    """The scene of a net; `style` and `building_outlines` say how its streets are lined."""
    lms: list[LandmarkGeom] = []
    for bs in nm.bus_stops.values():
        poly = nm.bus_stop_polygon(bs)
        c, h = nm.point_on_lane(bs.lane, (bs.start_m + bs.end_m) / 2)
        lms.append(LandmarkGeom(bs.id, "bus_stop", c, h, poly, 2.6, bs.lane))
    for pa in nm.parking_areas.values():
        poly = nm.parking_polygon(pa)
        c, h = nm.point_on_lane(pa.lane, (pa.start_m + pa.end_m) / 2,
                                nm.kerb_sign * (nm.lanes[pa.lane].width_m / 2 + pa.width_m / 2))
        lms.append(LandmarkGeom(pa.id, "parking_area", c, h, poly, 0.0, pa.lane))
    for poi in nm.pois.values():
        c = np.array([poi.x_m, poi.y_m])
        lane, h, d = nearest_lane_heading(nm, c)
        length, depth, height = POI_SIZES.get(poi.type, DEFAULT_POI_SIZE)
        lms.append(LandmarkGeom(poi.id, poi.type, c, h, geo.box_corners(c[0], c[1], h, length, depth),
                                height, lane or ""))
    centres = np.array([lm.centre for lm in lms]) if lms else np.zeros((0, 2))
    return StaticScene(nm, lms, centres, style, tuple(building_outlines))


class DrivableArea:
    """Is a world point on a car lane, a junction, a bus stop or a parking bay? Map-only (no libsumo).

    Built once per town; lanes and junctions are prefiltered by their bounding boxes.
    """

    def __init__(self, scene: StaticScene, margin_m: float = 0.2):
        nm = scene.netmap
        self.lanes = [ln for ln in nm.lanes.values() if ln.allows_car and ln.function in ("normal", "internal")
                      and len(ln.shape) >= 2]
        self.lane_boxes = np.array([np.r_[ln.shape.min(0) - ln.width_m, ln.shape.max(0) + ln.width_m]
                                    for ln in self.lanes]).reshape(-1, 4)
        self.polys = [j.shape for j in nm.junctions.values() if len(j.shape) >= 3]
        self.polys += [lm.footprint for lm in scene.landmarks if lm.kind in ("parking_area", "bus_stop")]
        self.poly_boxes = np.array([np.r_[p.min(0), p.max(0)] for p in self.polys]).reshape(-1, 4)
        self.margin_m = margin_m

    @staticmethod
    def _inside(boxes: np.ndarray, xy) -> np.ndarray:
        return np.flatnonzero((boxes[:, 0] <= xy[0]) & (xy[0] <= boxes[:, 2]) & (boxes[:, 1] <= xy[1])
                              & (xy[1] <= boxes[:, 3]))

    def contains(self, xy) -> bool:
        xy = np.asarray(xy, float)
        for i in self._inside(self.lane_boxes, xy):
            ln = self.lanes[i]
            s, d = geo.project(ln.shape, [xy])
            if -0.5 <= s[0] <= ln.length_m + 0.5 and abs(d[0]) <= ln.width_m / 2 + self.margin_m:
                return True
        return any(geo.points_in_polygon(self.polys[i], [xy])[0] for i in self._inside(self.poly_boxes, xy))
