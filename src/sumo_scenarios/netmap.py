"""Static map of a SUMO network read from its XML files: lanes, links, junctions, landmarks.

Read once per town and shared by the world (routing the ego), the renderer (what to draw)
and the annotator (where goals are). Plain XML parsing: no libsumo needed.
"""
from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lego_protocol import geometry as geo
from sumo_scenarios.towns import Town, TownError

DEFAULT_LANE_WIDTH_M = 3.2
PARKING_LOT_WIDTH_M = 3.2
CAR_CLASSES = {"passenger", "private"}


@dataclass
class Lane:
    id: str
    edge_id: str
    index: int
    shape: np.ndarray  # (N, 2) world, m
    width_m: float
    length_m: float
    speed_mps: float
    allows_car: bool
    function: str  # "normal", "internal", "crossing", "walkingarea"
    allows_pedestrian: bool = False  # a sidewalk, a crossing, a walking area (or a shared lane)
    allows_bicycle: bool = False

    @property
    def is_bike_lane(self) -> bool:
        """A lane of a street only cyclists may use."""
        return self.function == "normal" and self.allows_bicycle and not self.allows_car and not self.allows_pedestrian

    @property
    def is_sidewalk(self) -> bool:
        """A lane of a street only people may use."""
        return self.function == "normal" and self.allows_pedestrian and not self.allows_car


@dataclass
class Link:
    to_lane: str
    via_lane: str
    direction: str  # SUMO dir: s, l, r, t, L, R
    tl_id: str = ""
    tl_index: int = -1


@dataclass
class Junction:
    id: str
    x_m: float
    y_m: float
    shape: np.ndarray
    type: str


@dataclass
class BusStop:
    id: str
    name: str
    lane: str
    start_m: float
    end_m: float


@dataclass
class ParkingArea:
    id: str
    lane: str
    start_m: float
    end_m: float
    capacity: int
    width_m: float = PARKING_LOT_WIDTH_M


@dataclass
class Poi:
    id: str
    type: str
    x_m: float
    y_m: float


@dataclass
class NetMap:
    lanes: dict[str, Lane]
    links: dict[str, list[Link]]  # from lane id
    junctions: dict[str, Junction]
    edges_lanes: dict[str, list[str]]  # edge id -> lane ids by index
    edge_to: dict[str, str]  # edge id -> to-junction id
    bus_stops: dict[str, BusStop] = field(default_factory=dict)
    parking_areas: dict[str, ParkingArea] = field(default_factory=dict)
    pois: dict[str, Poi] = field(default_factory=dict)
    tl_junctions: set[str] = field(default_factory=set)
    internal_next: dict[str, str] = field(default_factory=dict)  # internal lane -> next lane
    internal_prev: dict[str, str] = field(default_factory=dict)  # internal lane -> lane before it
    # left-hand traffic (the net's `lefthand` attribute): lane 0 is still the kerb lane, but the kerb
    # is on the driver's left and higher indices lie to the right
    lefthand: bool = False
    _crossings: list | None = field(default=None, init=False, repr=False, compare=False)

    def crossings(self) -> list[Lane]:
        """The pedestrian crossings' lanes (found once)."""
        if self._crossings is None:
            self._crossings = [ln for ln in self.lanes.values() if ln.function == "crossing"]
        return self._crossings

    @property
    def kerb_sign(self) -> float:
        """Lateral direction (+1 left of travel, -1 right) from a lane toward the kerb."""
        return 1.0 if self.lefthand else -1.0

    @property
    def left_index_step(self) -> int:
        """How the lane index changes one lane to the driver's left."""
        return -1 if self.lefthand else 1

    # -- derived geometry --------------------------------------------------------------
    def lane_polygon(self, lane_id: str, s0: float = 0.0, s1: float | None = None) -> np.ndarray:
        ln = self.lanes[lane_id]
        centre = geo.sub_polyline(ln.shape, s0, ln.length_m if s1 is None else s1)
        return geo.band_polygon(centre, ln.width_m / 2, ln.width_m / 2)

    def point_on_lane(self, lane_id: str, s: float, lateral: float = 0.0) -> tuple[np.ndarray, float]:
        ln = self.lanes[lane_id]
        p, h = geo.interpolate(ln.shape, [s])
        n = np.array([-np.sin(h[0]), np.cos(h[0])])
        return p[0] + lateral * n, float(h[0])

    def parking_polygon(self, pa: ParkingArea) -> np.ndarray:
        """Footprint of the parking bays: a strip along the lane's kerb-side edge."""
        ln = self.lanes[pa.lane]
        centre = geo.sub_polyline(ln.shape, pa.start_m, pa.end_m)
        inner, k = ln.width_m / 2, self.kerb_sign
        return np.vstack([geo.offset(centre, k * inner), geo.offset(centre, k * (inner + pa.width_m))[::-1]])

    def parking_lots(self, pa: ParkingArea) -> list[tuple[np.ndarray, float]]:
        """Centre and heading of every lot, rear to front."""
        ln = self.lanes[pa.lane]
        lot = (pa.end_m - pa.start_m) / max(pa.capacity, 1)
        lat = self.kerb_sign * (ln.width_m / 2 + pa.width_m / 2)
        return [self.point_on_lane(pa.lane, pa.start_m + (i + 0.5) * lot, lat) for i in range(pa.capacity)]

    def bus_stop_polygon(self, bs: BusStop) -> np.ndarray:
        ln = self.lanes[bs.lane]
        centre = geo.sub_polyline(ln.shape, bs.start_m, bs.end_m)
        return geo.band_polygon(centre, ln.width_m / 2, ln.width_m / 2)

    def lane_arc(self, lane_id: str) -> np.ndarray:
        """Cumulative arc length along the lane's shape vertices (cached)."""
        cum = self._arc.get(lane_id)
        if cum is None:
            cum = self._arc[lane_id] = geo.cumulative_length(self.lanes[lane_id].shape)
        return cum

    def length_per_drawn(self, lane_id: str) -> float:
        """SUMO's lane length per metre of the lane's drawn shape: lane positions count the one,
        projections onto the shape the other (1 where they agree; an imported net may draw a lane
        metres shorter or longer than its length)."""
        return self.lanes[lane_id].length_m / max(self.lane_arc(lane_id)[-1], 1e-9)

    def car_lanes_of_edge(self, edge_id: str) -> list[str]:
        return [l for l in self.edges_lanes.get(edge_id, []) if self.lanes[l].allows_car]

    def successors(self, lane_id: str) -> list[Link]:
        return [lk for lk in self.links.get(lane_id, []) if self.lanes[lk.to_lane].allows_car]

    def predecessors(self, lane_id: str) -> list[str]:
        return self._preds.get(lane_id, [])

    def __post_init__(self) -> None:
        self._arc: dict[str, np.ndarray] = {}
        self._preds: dict[str, list[str]] = {}
        for frm, lks in self.links.items():
            for lk in lks:
                self._preds.setdefault(lk.to_lane, []).append(frm)


def _open(path: Path):
    return gzip.open(path, "rb") if str(path).endswith(".gz") else open(path, "rb")


def _shape(text: str | None) -> np.ndarray:
    if not text:
        return np.zeros((0, 2))
    pts = [tuple(map(float, p.split(",")[:2])) for p in text.split()]
    return np.array(pts, dtype=np.float64)


def _allows(vclass: str, allow: str | None, disallow: str | None) -> bool:
    """SUMO's default lane allows everything, unless told otherwise."""
    if allow is not None:
        return bool(set(allow.split()) & {vclass, "all"})
    return disallow is None or not ({vclass, "all"} & set(disallow.split()))


def _allows_car(allow: str | None, disallow: str | None) -> bool:
    if allow is not None:
        return bool(set(allow.split()) & (CAR_CLASSES | {"all"}))
    if disallow is not None:
        return not (set(disallow.split()) & CAR_CLASSES) and "all" not in disallow.split()
    return True


def load_netmap(town: Town) -> NetMap:
    try:
        with _open(town.net_file) as f:
            root = ET.parse(f).getroot()
    except (ET.ParseError, OSError) as e:
        raise TownError(f"cannot read net {town.net_file}: {e}") from e
    if root.tag != "net":
        raise TownError(f"{town.net_file} is not a SUMO network (root element <{root.tag}>)")
    lanes: dict[str, Lane] = {}
    edges_lanes: dict[str, list[str]] = {}
    edge_to: dict[str, str] = {}
    for e in root.iter("edge"):
        eid = e.get("id")
        func = e.get("function", "normal")
        if e.get("to"):
            edge_to[eid] = e.get("to")
        ids = []
        for ln in e.iter("lane"):
            shape = geo.dedupe(_shape(ln.get("shape")))
            if len(shape) < 2:
                continue
            lanes[ln.get("id")] = Lane(
                ln.get("id"), eid, int(ln.get("index", 0)), shape,
                float(ln.get("width", DEFAULT_LANE_WIDTH_M)), float(ln.get("length", 0.0)),
                float(ln.get("speed", 13.89)),
                func in ("normal", "internal") and _allows_car(ln.get("allow"), ln.get("disallow")),
                func, _allows("pedestrian", ln.get("allow"), ln.get("disallow")),
                func == "normal" and _allows("bicycle", ln.get("allow"), ln.get("disallow")),
            )
            ids.append(ln.get("id"))
        edges_lanes[eid] = ids
    links: dict[str, list[Link]] = {}
    internal_next: dict[str, str] = {}
    internal_prev: dict[str, str] = {}
    for c in root.iter("connection"):
        frm, to = c.get("from"), c.get("to")
        if c.get("fromLane") is None:
            continue
        fl, tl = f"{frm}_{c.get('fromLane')}", f"{to}_{c.get('toLane')}"
        via = c.get("via", "")
        if fl not in lanes or tl not in lanes:
            continue
        if frm.startswith(":"):  # inside a junction: internal lane -> next internal or normal lane
            internal_next[fl] = via or tl
            if via:
                internal_prev[via] = fl
            continue
        links.setdefault(fl, []).append(
            Link(tl, via, c.get("dir", "s"), c.get("tl", ""), int(c.get("linkIndex", -1))))
        if via:
            internal_prev[via] = fl
    junctions = {}
    for j in root.iter("junction"):
        if j.get("type") == "internal":
            continue
        junctions[j.get("id")] = Junction(j.get("id"), float(j.get("x")), float(j.get("y")),
                                          _shape(j.get("shape")), j.get("type", ""))
    tl_junctions = {t.get("id") for t in root.iter("tlLogic")}
    nm = NetMap(lanes, links, junctions, edges_lanes, edge_to, tl_junctions=tl_junctions,
                internal_next=internal_next, internal_prev=internal_prev,
                lefthand=root.get("lefthand", "false").lower() in ("true", "1"))
    for add in town.additional_files:
        _load_additional(nm, add)
    return nm


def _load_additional(nm: NetMap, path: Path) -> None:
    try:
        with _open(path) as f:
            root = ET.parse(f).getroot()
    except (ET.ParseError, OSError) as e:
        raise TownError(f"cannot read additional file {path}: {e}") from e
    for el in root:
        lane = el.get("lane")
        if lane is not None and lane not in nm.lanes:
            raise TownError(f"{path.name}: {el.tag} {el.get('id')!r} is on unknown lane {lane!r}")
        if el.tag in ("busStop", "trainStop"):
            nm.bus_stops[el.get("id")] = BusStop(el.get("id"), el.get("name", el.get("id")), lane,
                                                 float(el.get("startPos", 0)),
                                                 float(el.get("endPos", nm.lanes[lane].length_m)))
        elif el.tag == "parkingArea":
            nm.parking_areas[el.get("id")] = ParkingArea(
                el.get("id"), lane, float(el.get("startPos", 0)),
                float(el.get("endPos", nm.lanes[lane].length_m)),
                int(el.get("roadsideCapacity", 0)), float(el.get("width", PARKING_LOT_WIDTH_M)))
        elif el.tag == "poi":
            if lane is not None:
                p, _ = nm.point_on_lane(lane, float(el.get("pos", 0)), float(el.get("posLat", 0)))
                x, y = float(p[0]), float(p[1])
            else:
                x, y = float(el.get("x")), float(el.get("y"))
            nm.pois[el.get("id")] = Poi(el.get("id"), el.get("type", ""), x, y)
