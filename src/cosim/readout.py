"""The ego's read-out: a `Snapshot` of the world in its frame (lanes, road users, landmarks, the light
and the crossings ahead)."""
from __future__ import annotations

import math

import numpy as np

from cosim.crosswalks import STEPPING_ON_M, body_on, people_on
from cosim.route import Piece, centre_line
from cosim.world import SIDEWALK_RANGE_M, VehicleState, World
from lego_protocol import geometry as geo
from lego_protocol.snapshot import CrossingAhead, EgoState, Landmark, LaneLine, Obstacle, Snapshot, TrafficLightAhead


def snapshot(w: World, ahead_m: float = 50.0, behind_m: float = 50.0, max_obstacles: int = 5,
             obstacle_range_m: float = 50.0, landmark_range_m: float = 100.0) -> Snapshot:
    e, p = w.ego, w.ego_params
    pose = (e.x_m, e.y_m, e.yaw_rad)
    lane = w.ego_lane
    # the lane position tracks the body centre; the window is measured from the rear axle
    behind_m, ahead_m = behind_m + p.centre_m, ahead_m - p.centre_m
    centre, s_ego, fwd = centre_line(w.nm, lane, w.ego_lane_pos_m, w.route, behind_m, ahead_m)
    ego_line = _lane_line(w, lane, centre, pose, _ends(fwd, ahead_m))
    left, right = [], []
    ln = w.nm.lanes[lane]
    if not lane.startswith(":"):
        siblings = w.nm.car_lanes_of_edge(ln.edge_id)
        for sib in siblings:
            if sib == lane:
                continue
            poly, _, sib_fwd = centre_line(w.nm, sib, w.ego_lane_pos_m, w.route, behind_m, ahead_m)
            line = _lane_line(w, sib, poly, pose, _ends(sib_fwd, ahead_m))
            step = (w.nm.lanes[sib].index - ln.index) * w.nm.left_index_step
            (left if step > 0 else right).append(line)
    # nearest first
    left.sort(key=lambda l: w.nm.lanes[l.lane_id].index * w.nm.left_index_step)
    right.sort(key=lambda l: -w.nm.lanes[l.lane_id].index * w.nm.left_index_step)
    road_left = ln.width_m / 2 + sum(l.width_m for l in left)
    road_right = -(ln.width_m / 2 + sum(l.width_m for l in right))
    return Snapshot(w.step_index, round(w.sim_time_s, 6),
                    EgoState(e.x_m, e.y_m, e.yaw_rad, e.speed_mps, e.accel_mps2, e.steer_rad,
                             p.length_m, p.width_m, p.wheelbase_m, p.rear_overhang_m, lane),
                    ego_line, left, right, road_left, road_right,
                    _obstacles(w, pose, max_obstacles, obstacle_range_m),
                    _landmarks(w, pose, landmark_range_m), _lights(w, fwd),
                    crossings=_crossings(w, centre, ego_line))

def _lane_line(w, lane: str, poly: np.ndarray, pose, ends: bool) -> LaneLine:
    local = geo.world_to_local(poly, pose)
    s_all = geo.cumulative_length(local)
    s0, _ = geo.project(local, [(0.0, 0.0)])
    return LaneLine(lane, local, s_all - s0[0], w.nm.lanes[lane].width_m, ends)


def _ends(fwd: list[Piece], ahead_m: float) -> bool:
    """Whether the path ahead stopped short of its window: its last lane leads nowhere."""
    return sum(p.to_m - p.from_m for p in fwd) < ahead_m - 1e-6

def _obstacles(w, pose, k: int, rng: float) -> list[Obstacle]:
    """The `k` nearest road users within `rng`: vehicles and the people in the road; then up to `k`
    people on the sidewalks within `SIDEWALK_RANGE_M`, after them (a planner that reads the first
    `k` sees the road first)."""
    # only those within range are read in full; a millimetre over it, so that no rounding of the
    # distance drops one `_nearest` would keep
    reach = rng + 1e-3
    in_road, kerb = [], []
    for p in w.persons_near(pose[:2], reach):
        (in_road if w.in_road(p) else kerb).append(p)
    return _nearest(w.vehicles_near(pose[:2], reach) + in_road, pose, k, rng) + _nearest(kerb, pose, k,
                                                                                    min(rng, SIDEWALK_RANGE_M))

def _nearest(vehicles: list[VehicleState], pose, k: int, rng: float) -> list[Obstacle]:
    if not vehicles:
        return []
    local_all = geo.world_to_local(np.array([(v.x_m, v.y_m) for v in vehicles]), pose)
    dist_all = np.hypot(local_all[:, 0], local_all[:, 1])
    rows = [(float(dist_all[i]), vehicles[i], local_all[i]) for i in np.flatnonzero(dist_all <= rng)]
    rows.sort(key=lambda r: (r[0], r[1].id))
    out = []
    for _, veh, local in rows[:k]:
        rel_yaw = float(geo.wrap_angle(veh.yaw_rad - pose[2]))
        out.append(Obstacle(veh.id, veh.cls, float(local[0]), float(local[1]), rel_yaw,
                            veh.speed_mps * math.cos(rel_yaw), veh.speed_mps * math.sin(rel_yaw),
                            veh.length_m, veh.width_m, veh.parked))
    return out

def _landmarks(w, pose, rng: float) -> list[Landmark]:
    out = []
    for lm in w.scene.landmarks_near(pose[:2], rng):
        c = geo.world_to_local([lm.centre], pose)[0]
        out.append(Landmark(lm.id, lm.kind, float(c[0]), float(c[1]), geo.world_to_local(lm.footprint, pose)))
    return out

def _crossings(w, centre: np.ndarray, line: LaneLine, step_m: float = 0.5) -> list[CrossingAhead]:
    """The crossings the ego's body meets driving along its lane line (from a car's length back),
    nearest first, with the people on each (`cosim.crosswalks`)."""
    boxes = w.crossing_boxes()
    if not boxes or len(line.s_m) < 2:
        return []
    p = w.ego_params
    s = np.arange(-p.length_m, float(line.s_m[-1]), step_m)
    if len(s) < 2:
        return []
    xy = np.column_stack([np.interp(s, line.s_m, centre[:, 0]), np.interp(s, line.s_m, centre[:, 1])])
    heading = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    reach = float(line.s_m[-1]) + p.length_m
    c = np.array([w.ego.x_m, w.ego.y_m])
    out = []
    for box in boxes:
        if float(np.hypot(*(box.centre - c))) > reach + box.half_length_m:
            continue
        on = np.flatnonzero(body_on(box, xy, heading, p.length_m, p.width_m, p.rear_overhang_m))
        if not len(on) or s[on[-1]] < 0.0:
            continue  # not on the way, or left behind
        enter, leave = float(s[on[0]]), float(s[on[-1]])
        # everyone on a crossing, or stepping onto it, is within its box's reach (and a margin for
        # SUMO's walking stripes)
        near = w.persons_near(box.centre, math.hypot(box.half_length_m + STEPPING_ON_M, box.half_width_m) + 3.0)
        out.append(CrossingAhead(box.edge_id, enter, leave - enter + step_m, people_on(box, near)))
    out.sort(key=lambda cr: cr.distance_m)
    return out


def _lights(w, fwd: list[Piece]) -> list[TrafficLightAhead]:
    front = w.ego_params.length_m / 2  # pieces start at the body centre's lane position
    along = 0.0  # metres along the lanes' shapes: pieces count SUMO's lengths, which a net may draw otherwise
    for piece in fwd:
        if piece.to_m > piece.from_m:  # (a lane of no length adds nothing, and has no ratio)
            along += (piece.to_m - piece.from_m) / w.nm.length_per_drawn(piece.lane_id)
        lk = piece.link
        if lk is not None and lk.tl_id:
            dist = along - front
            if dist < -2.0:
                continue
            return [TrafficLightAhead(lk.tl_id, float(dist), w.tl_state(lk.tl_id, lk.tl_index))]
    return []
