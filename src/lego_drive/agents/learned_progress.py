"""Which of the command's steps the learned agent is on, and its own judgement of when one is done."""
from __future__ import annotations

import math

import numpy as np

from lego_drive.agents.learned_config import LearnedAgentConfig
from lego_protocol.messages import Observation

TURN_OF_KIND = {"turn_left": "left", "turn_right": "right", "straight": "straight"}


class StepProgress:
    """Which of the command's steps is under way, and the agent's own judgement of when it is done:
    a stop once the car has stood beside its goal, a pass goal once the body centre is beyond it
    (for a turn, also beyond a junction), a slow-down once it is `slow_past_m` beyond it
    (`slow_past_next_m` where another step follows)."""

    def __init__(self, n_steps: int):
        self.n_steps = n_steps
        self.index = 0
        self.stopped_since_s: float | None = None
        self.through_junction = False  # since the current step began (a turn is done only after one)
        self.step_lane = ""  # the lane the current step began in (a lane change's goal is beside it)
        self.changed_lane = False  # the car has been on another lane of that lane's edge since

    @property
    def finished(self) -> bool:
        return self.index >= self.n_steps

    def note(self, ego) -> None:
        """Remember where the car has been since the step began: from its first observation on, before
        its goal is confirmed too (a turn whose junction is crossed while the goal is still being
        found has still been made)."""
        self.through_junction = self.through_junction or ego.lane_id.startswith(":")
        if not self.step_lane and not ego.lane_id.startswith(":"):
            self.step_lane = ego.lane_id
        self.changed_lane = self.changed_lane or (ego.lane_id != self.step_lane and
                                                  ego.lane_id.rsplit("_", 1)[0] == self.step_lane.rsplit("_", 1)[0])

    def done(self, obs: Observation, goal_ego: np.ndarray, mode: str, kind: str, cfg: LearnedAgentConfig) -> bool:
        ego = obs.snapshot.ego
        c_off = ego.centre_offset_m
        if mode == "slow":  # kept slow until the body centre is this far beyond the goal
            past = cfg.slow_past_m if self.index == self.n_steps - 1 else cfg.slow_past_next_m
            return bool(goal_ego[0] < c_off - past)
        if mode != "stop":  # the body centre has passed the goal (for a turn: beyond the junction it turns at)
            return goal_ego[0] < c_off and (self.through_junction or kind not in TURN_OF_KIND)
        if math.hypot(goal_ego[0] - c_off, goal_ego[1]) <= cfg.stop_radius_m and ego.speed_mps < cfg.stopped_mps:
            self.stopped_since_s = self.stopped_since_s if self.stopped_since_s is not None else obs.sim_time_s
            return obs.sim_time_s - self.stopped_since_s >= cfg.stop_hold_s
        self.stopped_since_s = None
        return False

    def next(self, ego) -> None:
        """On to the next step (or past the last)."""
        if self.index >= self.n_steps - 1:
            self.index = self.n_steps
            return
        self.index += 1
        self.stopped_since_s = None
        self.through_junction = False
        self.step_lane = "" if ego.lane_id.startswith(":") else ego.lane_id
        self.changed_lane = False
