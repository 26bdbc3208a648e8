"""Where the learned agent thinks the step's goal is: a prediction checked against its words
(`plausible`), moved onto the lane they name (`snap_to_lane`) or behind the named parked vehicle
(`behind_named_vehicle`), and tracked in the world frame (`GoalTrack`, `GoalEstimator`)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lego_drive.agents.learned_config import DEFAULT_CONFIG, LearnedAgentConfig
from lego_drive.frenet import FrenetFrame
from lego_protocol import geometry as geo
from lego_protocol.messages import Observation
from lego_protocol.snapshot import LaneLine, Obstacle


def _pose(ego) -> tuple[float, float, float]:
    return ego.x_m, ego.y_m, ego.yaw_rad


def plausible(kind: str, goal_ego: np.ndarray, cfg: LearnedAgentConfig = DEFAULT_CONFIG) -> bool:
    """Whether a prediction (ego frame, y to the left, m) can be the goal of `kind`'s words: ahead, and
    on the side a turn or lane change goes; one that is not is dropped, and the lane, routed the way
    the command says, is followed instead."""
    lo, hi = {"turn_right": (-math.inf, -cfg.turn_side_m), "turn_left": (cfg.turn_side_m, math.inf),
              "lane_left": (cfg.lane_side_m, math.inf),
              "lane_right": (-math.inf, -cfg.lane_side_m)}.get(kind, (-math.inf, math.inf))
    return bool(goal_ego[0] > cfg.min_ahead_m and lo <= goal_ego[1] <= hi)


# the lane a goal of these kinds lies on: the ego lane (routed through the junction for a turn), or the
# nearest lane on the side of a lane change
LANE_OF_KIND = {"keep_lane": "ego", "turn_left": "ego", "turn_right": "ego", "straight": "ego",
                "lane_left": "left", "lane_right": "right"}


def snap_to_lane(obs: Observation, kind: str, goal_ego: np.ndarray, max_m: float, turned: bool = False,
                 changed: bool = False, bend_rad: float = DEFAULT_CONFIG.turn_bend_rad) -> np.ndarray:
    """`goal_ego` (ego frame, m) on the lane its words name (`lane_point`), or as it is where it cannot be put there."""
    p = lane_point(obs, kind, goal_ego, max_m, turned, changed, bend_rad)
    return goal_ego if p is None else p


def lane_point(obs: Observation, kind: str, goal_ego: np.ndarray, max_m: float, turned: bool = False,
               changed: bool = False, bend_rad: float = DEFAULT_CONFIG.turn_bend_rad) -> np.ndarray | None:
    """`goal_ego` (ego frame, m) moved onto the centre line of the lane a `kind` goal lies on, at the
    nearest point, if that is within `max_m` inside the snapshot's lane window; else None. A turn's
    goal lies on the road turned into: only the part of the routed lane heading 45 degrees or more
    away from the car (`bend_rad`) is looked at (nearer, the approach lane would take a point in the verge), or,
    once the car has `turned` (its lane no longer turns), the lane it is on. A lane change's goal lies
    on the lane beside the one the step began in: the lane it is on once it has `changed` lanes (the
    lane beside it then is one lane too far)."""
    snap = obs.snapshot
    which = "ego" if changed and kind in ("lane_left", "lane_right") else LANE_OF_KIND.get(kind)
    lines = {"ego": [snap.ego_lane], "left": snap.left_lanes[:1], "right": snap.right_lanes[:1]}.get(which, [])
    for line in lines:
        centre = np.asarray(line.centre, float)
        if kind in ("turn_left", "turn_right"):
            seg = np.diff(centre, axis=0)
            bends = np.flatnonzero(np.abs(np.arctan2(seg[:, 1], seg[:, 0])) >= bend_rad)
            if len(bends) and len(centre) - bends[0] >= 2:
                centre = centre[bends[0]:]
            elif not turned:
                return None  # the routed lane does not turn within its window (yet)
        fr = FrenetFrame(centre)
        (s,), (d,) = fr.to_frenet([tuple(goal_ego)])
        length = float(geo.cumulative_length(fr.centre)[-1])
        if abs(d) <= max_m and 0.0 < s < length - 1.0:
            xy, _ = fr.to_cartesian(np.array([s]), np.array([0.0]))
            return xy[0]
    return None


def lane_led_into(obs: Observation, led_world: np.ndarray, ahead_m: float, match_m: float) -> tuple[str, LaneLine] | None:
    """The lane beside the car's own that the last junction's connection led into, as (side, lane):
    `led_world`, the routed lane's centre line as the car saw it on the junction (world, m), lies
    `ahead_m` on from the car on the first lane to that side (within `match_m` of its centre) and not
    on the car's own lane. None where it lies on the car's lane, on no lane beside it, or behind. A car
    leaving a junction wide is put on the lane it ended up nearer to (downtown's left turn: the
    connection into J20_J21_2, the car on J20_J21_1, the goal passed 3.4 m to its side)."""
    snap = obs.snapshot
    pts = geo.world_to_local(np.asarray(led_world, float), _pose(snap.ego))
    own = snap.ego_lane
    fr = FrenetFrame(own.centre, float(own.s_m[0]))
    (s0,), _ = fr.to_frenet([(0.0, 0.0)])
    s, d = fr.to_frenet([tuple(q) for q in pts])
    ahead = np.flatnonzero(np.asarray(s) >= s0 + ahead_m)
    if not len(ahead):
        return None
    k = int(ahead[0])
    if abs(float(d[k])) < own.width_m / 2:
        return None
    side = "left" if d[k] > 0 else "right"
    lanes = snap.left_lanes if side == "left" else snap.right_lanes
    if not lanes:
        return None
    other = lanes[0]
    _, (d_other,) = FrenetFrame(other.centre, float(other.s_m[0])).to_frenet([tuple(pts[k])])
    return (side, other) if abs(float(d_other)) <= match_m else None


def onto_lane(line: LaneLine, goal_ego: np.ndarray) -> np.ndarray:
    """`goal_ego` (ego frame, m) moved onto `line`'s centre at the nearest point."""
    fr = FrenetFrame(line.centre, float(line.s_m[0]))
    (s,), _ = fr.to_frenet([tuple(goal_ego)])
    xy, _ = fr.to_cartesian(np.array([s]), np.array([0.0]))
    return xy[0]


def space_behind(o: Obstacle, ego_length_m: float, gap_m: float) -> np.ndarray:
    """Where the ego's body centre stands parked `gap_m` behind the obstacle `o` (ego frame, m)."""
    back = o.length_m / 2 + gap_m + ego_length_m / 2
    return np.array([o.x_m - back * math.cos(o.heading_rad), o.y_m - back * math.sin(o.heading_rad)])


def behind_named_vehicle(obs: Observation, target: str, goal_ego: np.ndarray, gate_m: float,
                         car_includes_van: bool = DEFAULT_CONFIG.car_includes_van,
                         gap_m: float = DEFAULT_CONFIG.park_gap_m) -> np.ndarray | None:
    """The space behind the parked `target` (car, bike, bus) in the obstacle list nearest to the
    predicted `goal_ego` (ego frame, m), within `gate_m`; None if there is none."""
    classes = {target, "van"} if target == "car" and car_includes_van else {target}
    ego = obs.snapshot.ego
    best, best_d = None, gate_m
    for o in obs.snapshot.obstacles:
        if not o.parked or o.cls not in classes or o.x_m <= 0.0:
            continue
        p = space_behind(o, ego.length_m, gap_m)
        d = float(np.hypot(*(p - goal_ego)))
        if d <= best_d:
            best, best_d = p, d
    return best


@dataclass
class GoalTrack:
    """A goal in the world frame, refined by weighted predictions; `confirmed` once the last few
    agree on one place while the car moved (a goal that travels with the car is no goal)."""

    point: np.ndarray | None = None
    weight: float = 0.0
    updates: int = 0
    frozen: bool = False
    confirmed: bool = False
    recent: list = field(default_factory=list)  # (goal xy, weight, ego xy) of the latest predictions

    def update(self, p: np.ndarray, w: float, fade: float) -> None:
        if self.frozen or w <= 0:
            return
        if self.point is None:
            self.point, self.weight = np.asarray(p, float), w
        else:
            keep = self.weight * fade
            self.point = (keep * self.point + w * np.asarray(p, float)) / (keep + w)
            self.weight = keep + w
        self.updates += 1

    def observe(self, p: np.ndarray, w: float, ego_xy: np.ndarray, cfg: "LearnedAgentConfig") -> None:
        """Update, and confirm once `confirm_predictions` in a row lie within `confirm_radius_m` of
        their mean while the ego moved `confirm_travel_m`, and the points of the last
        `confirm_drift_predictions` followed the car by less than `confirm_still_share` of its travel
        (`travel_share`): then the track restarts from those."""
        if self.frozen or w <= 0:
            return
        keep = max(cfg.confirm_predictions, cfg.confirm_drift_predictions)
        self.recent = (self.recent + [(np.asarray(p, float), w, np.asarray(ego_xy, float))])[-keep:]
        if self.confirmed:
            self.update(p, w, cfg.fade)
            return
        last = self.recent[-cfg.confirm_predictions:]
        if len(last) == cfg.confirm_predictions:
            pts = np.array([q for q, _, _ in last])
            ws = np.array([x for _, x, _ in last])
            mean = (ws[:, None] * pts).sum(0) / ws.sum()
            moved = float(np.hypot(*(last[-1][2] - last[0][2])))
            share = travel_share(np.array([q for q, _, _ in self.recent]), np.array([e for _, _, e in self.recent]))
            if (np.hypot(*(pts - mean).T).max() <= cfg.confirm_radius_m and moved >= cfg.confirm_travel_m
                    and share <= cfg.confirm_still_share):
                self.confirmed = True
                self.point, self.weight, self.updates = mean, float(ws.sum()), len(last)
                return
        self.update(p, w, cfg.fade)


def travel_share(points: np.ndarray, ego_xy: np.ndarray) -> float:
    """How far successive predicted points (world, m) went along the car's way per metre the car went
    (`ego_xy`, where it was at each): the least-squares slope, 0 for a target that stays put, 1 for a
    point at a fixed range ahead (the network's prior while the target is too far to see), below 0
    for one first seen too far and then nearer; inf if the car did not move. A slope over several
    predictions, where the first and last of three alone let a prior range through on noise
    (suburb's parking area at 60 m, predicted 30 m ahead every frame)."""
    way = ego_xy[-1] - ego_xy[0]
    n = float(np.hypot(*way))
    if n <= 0:
        return math.inf
    u = way / n
    s_ego, s_pt = (ego_xy - ego_xy[0]) @ u, (points - points[0]) @ u
    var = float(((s_ego - s_ego.mean()) ** 2).sum())
    return float(((s_ego - s_ego.mean()) * (s_pt - s_pt.mean())).sum()) / var if var > 0 else math.inf


class GoalEstimator:
    """Where the current step's goal is, in the world frame, from the goal network's predictions:
    tracked (a weighted running mean), confirmed for stops and slow-downs (successive predictions
    agree while the car moves), and frozen once near (nearer, the target leaves the frame)."""

    def __init__(self, cfg: LearnedAgentConfig):
        self.cfg = cfg
        self.track = GoalTrack()

    def freeze_if_near(self, ego, mode: str) -> bool:
        """Freeze a lane goal after enough updates, any usable goal within `freeze_within_m`; whether frozen."""
        track, cfg = self.track, self.cfg
        if track.point is not None:
            dist = float(np.hypot(*geo.world_to_local([track.point], _pose(ego))[0]))
            if (mode == "pass" and track.updates >= cfg.lane_goal_updates) or (
                    dist < cfg.freeze_within_m and (mode == "pass" or track.confirmed)):
                track.frozen = True
        return track.frozen

    def add(self, goal_ego: np.ndarray, conf: float, seen: bool, kind: str, mode: str, ego,
            on_named_lane: bool = False) -> None:
        """One prediction (ego frame, m) of confidence `conf`, weighed by its range and kept if its
        words allow it (`plausible`; one put `on_named_lane` need only be ahead: on a bend the lane
        beside can lie on either side of the car's heading)."""
        track, cfg = self.track, self.cfg
        rng = float(np.hypot(*goal_ego))
        weight = conf * (cfg.weight_range_m / max(rng, cfg.range_floor_m)) ** cfg.weight_range_power if seen else 0.0
        if weight > 0 and rng < cfg.freeze_within_m and track.point is not None and (mode == "pass" or track.confirmed):
            track.frozen, weight = True, 0.0  # nearer, the prediction is pulled forward: keep the goal found from further off
        if weight > 0 and plausible("" if on_named_lane else kind, goal_ego, cfg):
            world = geo.local_to_world([goal_ego], _pose(ego))[0]
            if mode == "pass":
                track.update(world, weight, cfg.fade)
            else:
                track.observe(world, weight, np.array([ego.x_m, ego.y_m]), cfg)
