"""A seeded sampler of planning scenes in the Frenet frame: lane changes, stops and lane keeping
among 2-5 obstacles on a two-lane road, the kind the closed loop produces.

Every scene is feasible by construction: a witness trajectory (a lane change at a random time, a
smooth speed blend, a stop) is drawn first within the limits, its end is the terminal state, and
obstacles are only kept where they clear the witness by a margin. The witness is not the
optimizer's start (that is the minimum-jerk path to the same terminal state), so obstacles can
still block the start: a solver that fails on a scene has failed on a solvable problem.
"""
from __future__ import annotations

import numpy as np
import torch

from lego_drive.planner.optimizer import OptimizerConfig, PlanningProblem
from lego_protocol.messages import PLAN_HORIZON_S

LANE_W = 3.5
KINDS = ("lane_change", "stop", "keep")
LIMITS = (16.0, 4.5, 0.25)  # v_max m/s, a_max m/s^2, kappa_max 1/m
WITNESS_CLEARANCE_M = 0.05  # obstacles clear the witness by this much beyond the optimizer's ellipse


def _blend(tau: np.ndarray) -> np.ndarray:
    """Quintic smoothstep: 0 -> 1 with zero velocity and acceleration at both ends."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def _witness(kind: str, v0: float, d0: float, rng: np.random.Generator, t: np.ndarray, horizon_s: float):
    """(x, y) samples of a trajectory that meets the limits and ends at rest laterally."""
    dt = t[1] - t[0]
    if kind == "stop":
        t_stop = rng.uniform(0.9, 1.0) * horizon_s  # peak deceleration 1.875 v0 / t_stop <= 4.2 m/s^2
        v = v0 * (1.0 - _blend(t / t_stop))
        d_f = rng.uniform(-0.3, 0.3)
        y = d0 + (d_f - d0) * _blend(t / horizon_s)
    else:
        lo, hi = ((3.0, 14.0) if kind == "lane_change" else (2.0, 13.0))
        vf = float(np.clip(v0 + (rng.uniform(-2, 2) if kind == "lane_change" else rng.uniform(-3, 1)), lo, hi))
        # a speed bump or dip on the way (falls back or pulls ahead of where the start would be)
        bump = rng.uniform(-6.0, 6.0) * np.sin(np.pi * t / horizon_s) ** 2
        v = np.clip(v0 + (vf - v0) * _blend(t / horizon_s) + bump, 0.5, LIMITS[0] - 1.0)
        if kind == "lane_change":
            dur = rng.uniform(3.0, 5.0)  # peak lateral acceleration 5.77 * 3.5 / dur^2 <= 2.3 m/s^2
            t1 = rng.uniform(0.0, horizon_s - dur)
            y = d0 + (LANE_W - d0) * _blend((t - t1) / dur)
        else:
            y = d0 - d0 * _blend(t / horizon_s)
    # trapezoidal integration of the speed: exact enough at 100 samples, and the terminal state
    # is read from the same samples
    x = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * dt)])
    return x, y, v


def _quintic(t: np.ndarray, T: float, p0: float, v0: float, p1: float, v1: float) -> np.ndarray:
    """The minimum-jerk path between two states at rest in acceleration: the optimizer's start."""
    tau = t / T
    h00, h10 = 1 - 10 * tau**3 + 15 * tau**4 - 6 * tau**5, tau - 6 * tau**3 + 8 * tau**4 - 3 * tau**5
    h01, h11 = 10 * tau**3 - 15 * tau**4 + 6 * tau**5, -4 * tau**3 + 7 * tau**4 - 3 * tau**5
    return h00 * p0 + h10 * T * v0 + h01 * p1 + h11 * T * v1


def random_scenes(n: int, seed: int = 0, k_slots: int = 5, horizon_s: float = PLAN_HORIZON_S,
                  dtype=torch.float64, config: OptimizerConfig = OptimizerConfig()
                  ) -> tuple[PlanningProblem, list[str]]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, horizon_s, config.n_samples)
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
        xw, yw, vw = _witness(kind, v0, d0, rng, t, horizon_s)
        init[i] = [0.0, d0, v0, 0.0, 0.0, 0.0]
        term[i] = [xw[-1], yw[-1], vw[-1], 0.0, 0.0, 0.0]
        xs = _quintic(t, horizon_s, 0.0, v0, xw[-1], vw[-1])
        ys = _quintic(t, horizon_s, d0, 0.0, yw[-1], 0.0)
        n_obs = rng.integers(2, 6)
        n_block = min(n_obs, rng.choice([0, 1, 2, 2]))  # obstacles on the minimum-jerk start's path
        placed = 0
        for attempt in range(400):
            if placed == n_obs:
                break
            blocking = placed < n_block and attempt < 300
            v = rng.uniform(0.0, 12.0) if rng.random() < 0.7 else 0.0
            length, width = (4.5, 1.8) if rng.random() < 0.85 else (12.0, 2.5)
            if blocking:  # where the start is at some time, in the lane it is in then
                k = rng.integers(15, len(t))
                lane = int(np.clip(np.round(ys[k] / LANE_W), 0, 1))
                s = xs[k] - v * t[k] + rng.uniform(-3.0, 3.0)
            else:
                lane = rng.integers(0, 2)
                s = rng.uniform(-25.0, 80.0)
            cand = np.array([s, lane * LANE_W + rng.uniform(-0.3, 0.3), v, 0.0, length, width])
            a = (length + config.ego_length_m) / 2 + config.obstacle_margin_m
            b = (width + config.ego_width_m) / 2 + config.obstacle_margin_m
            ox, oy = s + v * t, cand[1]
            if (((xw - ox) / (a + WITNESS_CLEARANCE_M)) ** 2 + ((yw - oy) / (b + WITNESS_CLEARANCE_M)) ** 2).min() < 1:
                continue  # it would block the witness
            if blocking and (((xs - ox) / a) ** 2 + ((ys - oy) / b) ** 2).min() >= 1:
                continue  # a blocker must sit on the start's path
            if any(abs(cand[1] - obs[i, j, 1]) < 2.5 and abs(cand[0] - obs[i, j, 0]) < 15 for j in range(placed)):
                continue  # two vehicles in one place
            obs[i, placed] = cand
            mask[i, placed] = 1.0
            placed += 1
    as_t = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
    lane = np.tile([-LANE_W / 2, 1.5 * LANE_W], (n, 1))
    limits = np.tile(LIMITS, (n, 1))
    return PlanningProblem(as_t(init), as_t(term), as_t(obs), as_t(mask), as_t(lane), as_t(limits)), kinds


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
