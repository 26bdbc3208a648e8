"""Ground-truth goals: from the scene and an atomic command, the goal region and point in the world.

Projected into a camera frame the region is the mask the goal network learns; the point is
what success is measured against. A command that the scene cannot support raises
`CommandError` saying why.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lego_protocol.commands import AtomicCommand, CommandError
from cosim.route import Piece, lanes_ahead, path_polyline, pieces_ahead, straight_route
from cosim.scene import StaticScene
from lego_protocol import geometry as geo
from lego_protocol.ego import EGO_BODY

SEARCH_M = 150.0
LANE_GOAL_AHEAD_M = 35.0
# half the length of a lane goal's region: at 35 m a 10 m stretch of lane is a sliver a few
# pixels tall, too thin to learn from, and anywhere on that stretch of the lane is right
LANE_REGION_HALF_M = 10.0
TURN_GOAL_INTO_M = 15.0
SLOW_SPEED_MPS = 3.0  # the speed a "slow down" command asks for
SLOW_SUCCESS_MPS = 4.0  # and the most that still counts as slowed down
PARK_GAP_M = 1.2
STOP_BEFORE_CROSSING_M = 1.5  # the front bumper this far before a crosswalk's near edge
BAY_APPROACH_M = 9.0  # free length a forward swerve into a bay needs behind the goal
FOLLOW_RANGE_M = 60.0  # "keep a safe distance to the car in front": how far ahead a lead counts
FOLLOW_GAP_M = 8.0
FOLLOW_HEADWAY_S = 2.0
TURN_DIRS = {"turn_left": ("l", "L"), "turn_right": ("r", "R"), "straight": ("s",)}


@dataclass
class Goal:
    command: AtomicCommand
    region: np.ndarray  # (N, 2) world polygon
    point: np.ndarray  # (2,) world: where the ego's body centre should be
    heading_rad: float
    lane_id: str  # lane of the goal point (for parking: the lane the bay is beside)
    route: list[str]  # edges the ego follows to reach it
    landmark_id: str = ""
    speed_limit_mps: float = 0.0  # for slow commands
    target_lanes: tuple[str, ...] = field(default_factory=tuple)
    blocking: tuple[str, ...] = ()  # parked vehicles standing in the region (see `allow_blocked`)

    @property
    def mode(self) -> str:
        return self.command.mode


@dataclass
class EgoOnMap:
    """Where the ego is, for grounding: lane, position of its body centre, route, body length."""

    lane_id: str
    pos_m: float
    route: list[str]
    length_m: float = EGO_BODY.length_m
    width_m: float = EGO_BODY.width_m


def ego_at_goal(nm, goal: "Goal") -> EgoOnMap:
    """Where a goal leaves the ego, to ground the step after it from: its lane, its point, its route."""
    lane = nm.lanes[goal.lane_id]
    s, _ = geo.project(lane.shape, [goal.point])
    return EgoOnMap(goal.lane_id, float(np.clip(s[0], 0.0, lane.length_m)), list(goal.route))


class _Path:
    """The ego's path ahead as a polyline with the lane pieces it is made of."""

    def __init__(self, scene: StaticScene, ego: EgoOnMap, route: list[str]):
        self.nm = scene.netmap
        self.pieces = pieces_ahead(self.nm, ego.lane_id, ego.pos_m, route, SEARCH_M)
        self.poly = path_polyline(self.nm, self.pieces)

    def lane_at(self, s: float) -> tuple[Piece, float]:
        for p in self.pieces:
            if p.start_s_m <= s <= p.start_s_m + (p.to_m - p.from_m) + 1e-6:
                return p, p.from_m + (s - p.start_s_m)
        p = self.pieces[-1]
        return p, p.to_m

    def band(self, s0: float, s1: float, half_width: float) -> np.ndarray:
        return geo.band_polygon(geo.sub_polyline(self.poly, s0, s1, step=1.0), half_width, half_width)

    def point(self, s: float) -> tuple[np.ndarray, float]:
        p, h = geo.interpolate(self.poly, [s])
        return p[0], float(h[0])

    def project(self, xy) -> tuple[float, float]:
        s, d = geo.project(self.poly, [xy])
        return float(s[0]), float(d[0])

    @property
    def length(self) -> float:
        return float(geo.cumulative_length(self.poly)[-1])


def ground(cmd: AtomicCommand, scene: StaticScene, ego: EgoOnMap, vehicles=(), allow_blocked: bool = False) -> Goal:
    """The goal for `cmd` seen from `ego`; `vehicles` are the other vehicles (world states).

    With `allow_blocked`, a park-behind or bus-stop goal whose space is taken is returned with
    the blockers listed (a scenario may then clear them) instead of raising.
    """
    nm = scene.netmap
    if ego.lane_id not in nm.lanes:
        raise CommandError(f"the ego is not on a known lane ({ego.lane_id!r})")
    if cmd.kind in TURN_DIRS:
        return _ground_turn(cmd, scene, ego)
    path = _Path(scene, ego, ego.route)
    width = nm.lanes[ego.lane_id].width_m
    if cmd.kind == "keep_lane" and cmd.target:
        return _ground_follow(cmd, scene, ego, path, vehicles)
    if cmd.kind == "keep_lane":
        s = min(LANE_GOAL_AHEAD_M, path.length - 2.0)
        if s < 10.0:
            raise CommandError("the lane ends too soon ahead to keep it")
        piece, _ = path.lane_at(s)
        pt, h = path.point(s)
        return Goal(cmd, path.band(s - LANE_REGION_HALF_M, s + LANE_REGION_HALF_M, width / 2), pt, h,
                    piece.lane_id, list(ego.route), target_lanes=(piece.lane_id,))
    if cmd.kind in ("lane_left", "lane_right"):
        return _ground_lane_change(cmd, scene, ego)
    if cmd.kind == "stop_bus_stop":
        return _ground_bus_stop(cmd, scene, ego, path, vehicles, allow_blocked)
    if cmd.kind == "park_area":
        return _ground_parking(cmd, scene, ego, path, vehicles)
    if cmd.kind == "park_behind":
        return _ground_behind(cmd, scene, ego, path, vehicles, allow_blocked)
    if cmd.kind in ("stop_at", "slow_at"):
        return _ground_poi(cmd, scene, ego, path)
    if cmd.kind == "stop_crossing":
        return _ground_crossing(cmd, scene, ego, path)
    raise CommandError(f"no annotator for command kind {cmd.kind!r}")


def _ground_lane_change(cmd, scene, ego) -> Goal:
    nm = scene.netmap
    ln = nm.lanes[ego.lane_id]
    if ego.lane_id.startswith(":"):
        raise CommandError("cannot change lanes inside a junction")
    want = ln.index + nm.left_index_step * (1 if cmd.kind == "lane_left" else -1)
    side = "left" if cmd.kind == "lane_left" else "right"
    target = next((l for l in nm.car_lanes_of_edge(ln.edge_id) if nm.lanes[l].index == want), None)
    if target is None:
        raise CommandError(f"there is no lane to the {side} of lane {ego.lane_id}")
    tl = nm.lanes[target]
    pos = ego.pos_m + LANE_GOAL_AHEAD_M
    if pos > tl.length_m - 3.0:
        raise CommandError(f"lane {target} ends {tl.length_m - ego.pos_m:.0f} m ahead: too soon for a lane change")
    pt, h = nm.point_on_lane(target, pos)
    return Goal(cmd, nm.lane_polygon(target, pos - LANE_REGION_HALF_M, min(pos + LANE_REGION_HALF_M, tl.length_m)),
                pt, h, target, list(ego.route),
                target_lanes=(target,))


def _ground_turn(cmd, scene, ego) -> Goal:
    nm = scene.netmap
    dirs = TURN_DIRS[cmd.kind]
    for route_prefix, lane_id, options in lanes_ahead(nm, ego.lane_id, ego.pos_m, ego.route, SEARCH_M):
        match = [lk for lk in options if lk.direction in dirs]
        distinct = {lk.direction for lk in options}
        if match and (len(distinct) > 1 or cmd.kind == "straight"):
            lk = match[0]
            to = nm.lanes[lk.to_lane]
            pos = min(TURN_GOAL_INTO_M, to.length_m - 3.0)
            pt, h = nm.point_on_lane(lk.to_lane, pos)
            route = route_prefix + straight_route(nm, lk.to_lane)
            # done on any lane of the exit road a turn that way reaches from the approach road: the
            # goal is on one of them, but a driver who took the turn from the other lane took it too
            approach = nm.car_lanes_of_edge(nm.lanes[lane_id].edge_id)
            exits = sorted({k.to_lane for a in approach for k in nm.successors(a)
                            if k.direction in dirs and nm.lanes[k.to_lane].edge_id == to.edge_id})
            return Goal(cmd, nm.lane_polygon(lk.to_lane, max(pos - 5, 0), pos + 5), pt, h, lk.to_lane, route,
                        target_lanes=tuple(exits))
        edge = nm.lanes[lane_id].edge_id
        others = [l for l in nm.car_lanes_of_edge(edge) if any(k.direction in dirs for k in nm.successors(l))]
        if others and len(distinct) > 1:
            raise CommandError(f"{cmd.kind.replace('_', ' ')} at the next junction needs lane "
                               f"{others[0]}, the ego is on {lane_id}")
    raise CommandError(f"no junction within {SEARCH_M:.0f} m ahead allows {cmd.kind.replace('_', ' ')}")


def _occupied(region: np.ndarray, vehicles, ignore: str = "") -> list[str]:
    out = []
    c = region.mean(axis=0)
    for v in vehicles:
        if v.id == ignore or math.hypot(v.x_m - c[0], v.y_m - c[1]) > 25:
            continue
        corners = v.corners()
        if geo.points_in_polygon(region, corners).any() or geo.points_in_polygon(corners, region).any() \
                or geo.points_in_polygon(region, [(v.x_m, v.y_m)])[0]:
            out.append(v.id)
    return out


def _ground_bus_stop(cmd, scene, ego, path: _Path, vehicles, allow_blocked: bool = False) -> Goal:
    nm = scene.netmap
    lanes_ahead = {p.lane_id: p for p in path.pieces}
    best = None
    for bs in nm.bus_stops.values():
        p = lanes_ahead.get(bs.lane)
        if p is None:
            continue
        mid = (bs.start_m + bs.end_m) / 2
        s = p.start_s_m + (mid - p.from_m)
        if s >= 10.0 and (best is None or s < best[0]):
            best = (s, bs)
    if best is None:
        raise CommandError(f"no bus stop on the road within {SEARCH_M:.0f} m ahead")
    s, bs = best
    pt, h = nm.point_on_lane(bs.lane, (bs.start_m + bs.end_m) / 2)
    region = nm.bus_stop_polygon(bs)
    blocked = [v for v in vehicles if v.id in _occupied(region, vehicles) and not v.parked]
    if blocked and not allow_blocked:
        raise CommandError(f"bus stop {bs.id} is blocked by {blocked[0].id}")
    return Goal(cmd, region, pt, h, bs.lane, list(ego.route), landmark_id=bs.id, target_lanes=(bs.lane,),
                blocking=tuple(v.id for v in blocked))


def _ground_parking(cmd, scene, ego, path: _Path, vehicles) -> Goal:
    nm = scene.netmap
    lanes_ahead = {p.lane_id: p for p in path.pieces}
    full = []
    for pa in sorted(nm.parking_areas.values(),
                     key=lambda a: lanes_ahead[a.lane].start_s_m + a.start_m if a.lane in lanes_ahead else 1e9):
        p = lanes_ahead.get(pa.lane)
        if p is None:
            continue
        ln = nm.lanes[pa.lane]
        lot_len = (pa.end_m - pa.start_m) / max(pa.capacity, 1)
        for i, (c, h) in enumerate(nm.parking_lots(pa)):
            s = p.start_s_m + (pa.start_m + (i + 0.5) * lot_len - p.from_m)
            if s < 15.0 or i * lot_len < BAY_APPROACH_M:  # the swerve into the lot must stay in the bay
                continue
            region = geo.box_corners(c[0], c[1], h, lot_len, pa.width_m)
            back = c - (lot_len + BAY_APPROACH_M) / 2 * np.array([math.cos(h), math.sin(h)])
            approach = geo.box_corners(back[0], back[1], h, BAY_APPROACH_M, pa.width_m)
            if not _occupied(region, vehicles) and not _occupied(approach, vehicles):
                return Goal(cmd, region, c, h, ln.id, list(ego.route), landmark_id=pa.id,
                            target_lanes=(ln.id,))
        full.append(pa.id)
    if full:
        raise CommandError(f"parking area {full[0]} ahead has no free lot")
    raise CommandError(f"no parking area on the road within {SEARCH_M:.0f} m ahead")


def space_behind(x_m: float, y_m: float, yaw_rad: float, length_m: float, ego_length_m: float) -> np.ndarray:
    """Where the ego's body centre parks behind a vehicle (centre x, y, heading, length): a gap of
    `PARK_GAP_M` between them. In whatever frame the vehicle's pose is given."""
    back = length_m / 2 + PARK_GAP_M + ego_length_m / 2
    return np.array([x_m - back * math.cos(yaw_rad), y_m - back * math.sin(yaw_rad)])


def _ground_behind(cmd, scene, ego, path: _Path, vehicles, allow_blocked: bool = False) -> Goal:
    cands = []
    for v in vehicles:
        if v.cls != cmd.target or not v.parked:
            continue
        s, d = path.project((v.x_m, v.y_m))
        if 12.0 <= s <= path.length and abs(d) <= 7.0:
            cands.append((s, v))
    if not cands:
        raise CommandError(f"no parked {cmd.target} within {SEARCH_M:.0f} m ahead")
    s, v = min(cands, key=lambda c: c[0])
    c = space_behind(v.x_m, v.y_m, v.yaw_rad, v.length_m, ego.length_m)
    if not _in_bay(scene, c):
        # SUMO parks a vehicle that stops at the kerb (a bus at its stop) beside the lane: the
        # space behind it is on the lane, not on the verge beside it
        sc, dc = path.project(c)
        piece, _ = path.lane_at(sc)
        half = max(scene.netmap.lanes[piece.lane_id].width_m / 2 - ego.width_m / 2 - 0.1, 0.0)
        on, h = path.point(sc)
        c = on + float(np.clip(dc, -half, half)) * np.array([-math.sin(h), math.cos(h)])
    region = geo.box_corners(c[0], c[1], v.yaw_rad, ego.length_m + 1.0, max(ego.width_m + 0.4, v.width_m))
    back = c - (ego.length_m + 1.0 + BAY_APPROACH_M) / 2 * np.array([math.cos(v.yaw_rad), math.sin(v.yaw_rad)])
    approach = geo.box_corners(back[0], back[1], v.yaw_rad, BAY_APPROACH_M, max(ego.width_m + 0.4, v.width_m))
    blocking = sorted(set(_occupied(region, vehicles, ignore=v.id)) | set(_occupied(approach, vehicles, ignore=v.id)))
    if blocking and not allow_blocked:
        raise CommandError(f"no room behind the {cmd.target} ({v.id}): {blocking[0]} is there")
    piece, _ = path.lane_at(path.project(c)[0])
    return Goal(cmd, region, c, float(v.yaw_rad), piece.lane_id, list(ego.route), landmark_id=v.id,
                target_lanes=(piece.lane_id,), blocking=tuple(blocking))


def _ground_follow(cmd, scene, ego, path: _Path, vehicles) -> Goal:
    """Keep the lane behind the nearest moving vehicle ahead on it, a time gap back."""
    width = scene.netmap.lanes[ego.lane_id].width_m
    cands = []
    for v in vehicles:
        if v.parked or v.cls not in (cmd.target, "van" if cmd.target == "car" else cmd.target):
            continue
        sv, dv = path.project((v.x_m, v.y_m))
        if 0.0 < sv <= FOLLOW_RANGE_M and abs(dv) <= width / 2:
            cands.append((sv, v))
    if not cands:
        raise CommandError(f"no moving {cmd.target} ahead in this lane within {FOLLOW_RANGE_M:.0f} m")
    sv, v = min(cands, key=lambda c: c[0])
    s = sv - v.length_m / 2 - max(FOLLOW_GAP_M, FOLLOW_HEADWAY_S * v.speed_mps) - ego.length_m / 2
    if s < 10.0:
        raise CommandError(f"the {cmd.target} ahead ({v.id}) is already closer than a safe gap")
    piece, _ = path.lane_at(s)
    pt, h = path.point(s)
    return Goal(cmd, path.band(s - LANE_REGION_HALF_M, s + LANE_REGION_HALF_M, width / 2), pt, h, piece.lane_id,
                list(ego.route), landmark_id=v.id,
                target_lanes=(piece.lane_id,))


def _in_bay(scene: StaticScene, xy) -> bool:
    return any(lm.kind == "parking_area" and geo.points_in_polygon(lm.footprint, [xy])[0]
               for lm in scene.landmarks_near(xy, 60.0))


def crossings_ahead(nm, path: "_Path") -> list[tuple[float, str, float]]:
    """(path position where it meets the path, crossing edge, crossing width) of every pedestrian
    crossing the path goes over, nearest first."""
    out = []
    for ln in nm.crossings():
        if len(ln.shape) < 2:
            continue
        (sa, da), (sb, db) = path.project(ln.shape[0]), path.project(ln.shape[-1])
        if da * db >= 0 or abs(sa - sb) > ln.width_m + 2.0:  # both ends on one side: not across this path
            continue
        out.append((sa + (sb - sa) * da / (da - db), ln.edge_id, ln.width_m))
    return sorted(out)


def _ground_crossing(cmd, scene, ego, path: _Path) -> Goal:
    """The stop line before the next pedestrian crossing: the car's front `STOP_BEFORE_CROSSING_M`
    short of the crossing's near edge."""
    nm = scene.netmap
    back = STOP_BEFORE_CROSSING_M + ego.length_m / 2
    for s_cross, edge, width in crossings_ahead(nm, path):
        s = s_cross - width / 2 - back
        if s < 8.0:
            continue  # too near to stop before (or already on it)
        pt, h = path.point(s)
        piece, _ = path.lane_at(s)
        half = nm.lanes[piece.lane_id].width_m / 2
        return Goal(cmd, path.band(s - 3.0, s + 1.0, half), pt, h, piece.lane_id, list(ego.route),
                    landmark_id=edge, target_lanes=(piece.lane_id,))
    raise CommandError(f"no pedestrian crossing within {SEARCH_M:.0f} m ahead")


def _ground_poi(cmd, scene, ego, path: _Path) -> Goal:
    nm = scene.netmap
    width = nm.lanes[ego.lane_id].width_m
    cands = []
    for lm in scene.landmarks:
        if lm.kind != cmd.target:
            continue
        s, d = path.project(lm.centre)
        if not (10.0 <= s <= path.length - 2.0) or abs(d) > 30.0:
            continue
        if (cmd.side == "left" and d <= 0) or (cmd.side == "right" and d >= 0):
            continue
        cands.append((s, lm))
    if not cands:
        where = f" on the {cmd.side}" if cmd.side else ""
        raise CommandError(f"no {cmd.target.replace('_', ' ')}{where} within {SEARCH_M:.0f} m ahead")
    s, lm = min(cands, key=lambda c: c[0])
    pt, h = path.point(s)
    piece, _ = path.lane_at(s)
    return Goal(cmd, path.band(s - 6, s + 6, width / 2), pt, h, piece.lane_id, list(ego.route),
                landmark_id=lm.id, speed_limit_mps=SLOW_SPEED_MPS if cmd.kind == "slow_at" else 0.0,
                target_lanes=(piece.lane_id,))
