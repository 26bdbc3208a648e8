"""Whether the ego has done its current step: the one judgement the closed loop and the Gymnasium
env share.

- stop: standing (below `STOPPED_MPS`) within `SUCCESS_RADIUS_M` of the goal for `STOPPED_FOR_S`;
  reached off the road it ends the episode without success;
- pass (lanes, turns) and slow: when the body centre crosses the line through the goal across
  its heading from behind (a start beyond that line is not a pass), it must be within the radius,
  on one of the goal's target lanes (a junction lane counts as the lane it leads into) and never
  have left the road; a slow-down must also have kept to `SLOW_SUCCESS_MPS` within the radius. A
  goal passed otherwise is missed for good.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cosim.annotate import SLOW_SUCCESS_MPS, Goal
from cosim.world import STEP_S
from sumo_scenarios.netmap import NetMap

SUCCESS_RADIUS_M = 3.0
STOPPED_MPS = 0.1
STOPPED_FOR_S = 1.0

DONE, REACHED_OFFROAD, PENDING = "done", "reached_offroad", ""


@dataclass
class StepJudge:
    goal: Goal
    netmap: NetMap
    distance_m: float = math.inf  # to the goal: now (stops), or when it was passed (pass, slow)
    passed: bool = False
    passed_on_target_lane: bool | None = None
    speed_near_goal_mps: float = 0.0  # the most within the radius (slow-downs)
    _stopped_steps: int = 0
    _behind: bool = False  # the centre has been behind the line through the goal (pass and slow goals)
    _heading: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._heading = np.array([math.cos(self.goal.heading_rad), math.sin(self.goal.heading_rad)])

    def update(self, centre_xy: np.ndarray, speed_mps: float, lane_id: str, offroad: bool) -> str:
        """One simulation step: `DONE`, `REACHED_OFFROAD` (a stop reached after leaving the road)
        or `PENDING`. `offroad`: whether the ego has left the road at any time in the episode."""
        c = np.asarray(centre_xy, float)
        dist = float(np.hypot(*(c - self.goal.point)))
        if self.goal.mode == "stop":
            near = speed_mps < STOPPED_MPS and dist <= SUCCESS_RADIUS_M
            self._stopped_steps = self._stopped_steps + 1 if near else 0
            self.distance_m = dist
            if self._stopped_steps * STEP_S >= STOPPED_FOR_S:
                return REACHED_OFFROAD if offroad else DONE
            return PENDING
        if dist <= SUCCESS_RADIUS_M:
            self.speed_near_goal_mps = max(self.speed_near_goal_mps, speed_mps)
        if self.passed:
            return PENDING
        self.distance_m = dist
        if float((c - self.goal.point) @ self._heading) < 0.0:
            self._behind = True
            return PENDING
        if not self._behind:  # past the line before ever being behind it: not this way yet (a turn
            return PENDING    # at an acute corner can start beyond the line through its goal)
        self.passed = True
        self.passed_on_target_lane = self._on_target_lane(lane_id)
        ok = self.passed_on_target_lane and dist <= SUCCESS_RADIUS_M and not offroad
        if self.goal.mode == "slow":
            ok = ok and self.speed_near_goal_mps <= SLOW_SUCCESS_MPS
        return DONE if ok else PENDING

    def _on_target_lane(self, lane_id: str) -> bool:
        """A junction lane counts as the lane it leads into (on a real net the goal can lie just past
        a long junction lane) and as the lane it comes from (a goal at the very end of its lane, where
        a junction of two edges begins: Ingolstadt's right turns were crossed 0.18 m from the goal
        point, on the junction lane leaving the target lane)."""
        targets = self.goal.target_lanes
        return lane_id in targets or any(lane in targets for step in (self.netmap.internal_next,
                                                                      self.netmap.internal_prev)
                                         for lane in _through_junction(lane_id, step))


def _through_junction(lane_id: str, step: dict[str, str], hops: int = 4):
    """The lanes reached from a junction lane by following `step` (the net's `internal_next` or
    `internal_prev`), up to and including the first normal lane; nothing from a normal lane."""
    for _ in range(hops):
        if not lane_id.startswith(":"):
            return
        lane_id = step.get(lane_id, "")
        yield lane_id
