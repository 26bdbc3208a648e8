"""Infractions and a driving score, counted the way the CARLA leaderboard counts them.

    driving_score = route_completion x penalty
    route_completion = the share of the way to the goal(s) covered (1 on success), times the share
                       of the driven distance that was on the road and the right way round
    penalty = product over infractions of factor ** count

The factors are the leaderboard's: a collision with a person 0.50, with a cyclist 0.60 (counted
apart), with a moving vehicle 0.60, with a parked vehicle or a static object (a building, a tree,
a lamp post, a kiosk) 0.65, a red
light run 0.70, a blocked ego (no progress for `BLOCKED_AFTER_S` seconds, not counting time spent
waiting at a red light) 0.70 and the episode ends. Ours: a crossing driven over while a person
was on it 0.80 (the leaderboard's factor for not stopping at a stop sign, the nearest failure to
yield it counts). Off-road and wrong-way driving are not factors; as in the leaderboard, the
distance driven so is taken out of the route completion.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

PENALTY_FACTORS = {"collisions_pedestrian": 0.50, "collisions_cyclist": 0.60, "collisions_vehicle": 0.60,
                   "collisions_parked": 0.65,
                   "collisions_static": 0.65, "red_light_runs": 0.70, "blocked": 0.70, "crossing_not_yielded": 0.80}
BLOCKED_AFTER_S = 30.0
PROGRESS_M = 1.0  # moving this far counts as progress


@dataclass
class Infractions:
    collisions_pedestrian: int = 0
    collisions_cyclist: int = 0  # a bicycle being ridden (a parked one is collisions_parked)
    collisions_vehicle: int = 0
    collisions_parked: int = 0
    collisions_static: int = 0
    red_light_runs: int = 0
    offroad_s: float = 0.0
    wrong_way_s: float = 0.0
    blocked: int = 0
    crossing_not_yielded: int = 0  # crossings driven over while a person was on them
    driven_m: float = 0.0
    offroad_m: float = 0.0
    wrong_way_m: float = 0.0

    def penalty(self) -> float:
        return math.prod(PENALTY_FACTORS[k] ** getattr(self, k) for k in PENALTY_FACTORS)

    def on_road_share(self) -> float:
        if self.driven_m <= 0:
            return 1.0
        return max(0.0, 1.0 - (self.offroad_m + self.wrong_way_m) / self.driven_m)

    def to_dict(self) -> dict:
        return {k: round(v, 3) if isinstance(v, float) else v for k, v in asdict(self).items()}


def route_completion(steps_done: int, n_steps: int, start_distance_m: float | None,
                     distance_m: float | None, success: bool) -> float:
    """Completed steps plus the covered share of the current one's way, over all steps."""
    if success:
        return 1.0
    if n_steps <= 0:
        return 0.0
    part = 0.0
    if start_distance_m and distance_m is not None and start_distance_m > 0:
        part = min(max(1.0 - distance_m / start_distance_m, 0.0), 1.0)
    return min((steps_done + part) / n_steps, 1.0)


def driving_score(infractions: Infractions, completion: float) -> float:
    return completion * infractions.on_road_share() * infractions.penalty()


class BlockedClock:
    """Seconds without progress: reset whenever the ego has moved `PROGRESS_M` from where the
    clock last started, paused while it waits at a red light."""

    def __init__(self):
        self.anchor = None
        self.idle_s = 0.0

    def update(self, xy, dt_s: float, waiting_at_red: bool) -> float:
        if self.anchor is None or math.dist(self.anchor, xy) >= PROGRESS_M:
            self.anchor, self.idle_s = (float(xy[0]), float(xy[1])), 0.0
        elif not waiting_at_red:
            self.idle_s += dt_s
        return self.idle_s
