"""A seeded sampler of planning scenes in the Frenet frame: lane changes, stops and lane keeping
among 2-5 obstacles on a two-lane road, the kind the closed loop produces."""
from __future__ import annotations

import numpy as np
import torch

from lego_drive.planner.optimizer import PlanningProblem

LANE_W = 3.5
KINDS = ("lane_change", "stop", "keep")


def random_scenes(n: int, seed: int = 0, k_slots: int = 5, horizon_s: float = 6.0,
                  dtype=torch.float64) -> tuple[PlanningProblem, list[str]]:
    rng = np.random.default_rng(seed)
    init = np.zeros((n, 6))
    term = np.zeros((n, 6))
    obs = np.zeros((n, k_slots, 6))
    mask = np.zeros((n, k_slots))
    kinds = []
    for i in range(n):
        kind = KINDS[i % 3]
        kinds.append(kind)
        v0 = rng.uniform(4.0, 12.0)
        d0 = rng.uniform(-0.3, 0.3)
        init[i] = [0.0, d0, v0, 0.0, 0.0, 0.0]
        if kind == "lane_change":
            vf = np.clip(v0 + rng.uniform(-2, 2), 3.0, 14.0)
            term[i] = [horizon_s * (v0 + vf) / 2, LANE_W, vf, 0.0, 0.0, 0.0]
        elif kind == "stop":
            term[i] = [rng.uniform(0.45, 0.6) * v0 * horizon_s, rng.uniform(-0.3, 0.3), 0.0, 0.0, 0.0, 0.0]
        else:
            vf = np.clip(v0 + rng.uniform(-3, 1), 2.0, 13.0)
            term[i] = [horizon_s * (v0 + vf) / 2, 0.0, vf, 0.0, 0.0, 0.0]
        n_obs = rng.integers(2, 6)
        placed = 0
        for _ in range(50):
            if placed == n_obs:
                break
            lane = rng.integers(0, 2)
            s = rng.uniform(-25.0, 80.0)
            v = rng.uniform(0.0, 12.0) if rng.random() < 0.7 else 0.0
            length, width = (4.5, 1.8) if rng.random() < 0.85 else (12.0, 2.5)
            cand = np.array([s, lane * LANE_W + rng.uniform(-0.3, 0.3), v, 0.0, length, width])
            # keep clear of the ego at the start and of the goal at the end (a feasible scene)
            start_gap = abs(cand[0]) - (length + 4.6) / 2 - 4.0
            goal_s = cand[0] + v * horizon_s
            goal_gap = abs(goal_s - term[i, 0]) - (length + 4.6) / 2 - 3.0
            same_lane_start = abs(cand[1] - d0) < 2.5
            same_lane_goal = abs(cand[1] - term[i, 1]) < 2.5
            if (same_lane_start and start_gap < 0) or (same_lane_goal and goal_gap < 0):
                continue
            if same_lane_start and cand[0] > 0 and v < v0 and (cand[0] - (v0 - v) * horizon_s) < 8 \
                    and kind != "lane_change":
                continue  # a slower car we would have to run into
            if any(abs(cand[1] - obs[i, j, 1]) < 2.5 and abs(cand[0] - obs[i, j, 0]) < 15 for j in range(placed)):
                continue
            obs[i, placed] = cand
            mask[i, placed] = 1.0
            placed += 1
    t = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
    lane = np.tile([-LANE_W / 2, 1.5 * LANE_W], (n, 1))
    limits = np.tile([16.0, 4.5, 0.25], (n, 1))
    return PlanningProblem(t(init), t(term), t(obs), t(mask), t(lane), t(limits)), kinds


def infeasible_scenes(n: int, dtype=torch.float64) -> PlanningProblem:
    """Obstacles parked on the goal: no trajectory can satisfy every constraint."""
    prob, _ = random_scenes(n, seed=99, dtype=dtype)
    ob = prob.obstacles.clone()
    ob[:, 0] = torch.stack([prob.term[:, 0], prob.term[:, 1], torch.zeros(n, dtype=dtype),
                            torch.zeros(n, dtype=dtype), torch.full((n,), 4.5, dtype=dtype),
                            torch.full((n,), 1.8, dtype=dtype)], dim=1)
    m = prob.obstacle_mask.clone()
    m[:, 0] = 1.0
    return PlanningProblem(prob.init, prob.term, ob, m, prob.lane, prob.limits)
