"""Planner speed and quality against IPOPT on the same seeded scenes, one thread.

- ms per problem of the torch layer at batch 1, 16, 64, 256 (float64, CPU, default iterations);
- IPOPT (CasADi SX, warm-started from the same minimum-jerk guess, 1 thread) ms per scene,
  on the full problem and without the curvature rows;
- cost ratio (torch / IPOPT) and max violation of both where IPOPT succeeds;
- forward + backward ms at batch 64.
"""
from __future__ import annotations

import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread, timed  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lego_drive.planner import OptimizerConfig, PlanningProblem, TrajectoryOptimizer  # noqa: E402
from lego_drive.planner.reference import IpoptSolver  # noqa: E402
from lego_drive.planner.scenes import random_scenes  # noqa: E402

N_IPOPT = 12


def take(prob: PlanningProblem, idx) -> PlanningProblem:
    return PlanningProblem(*(getattr(prob, k)[idx] for k in
                             ("init", "term", "obstacles", "obstacle_mask", "lane", "limits")))


def main() -> None:
    single_thread()
    cfg = OptimizerConfig()
    opt = TrajectoryOptimizer(cfg)
    prob, _ = random_scenes(256, seed=11)
    out = {"iterations": cfg.iterations, "dtype": "float64"}
    for b in (1, 16, 64, 256):
        p = take(prob, slice(0, b))
        ts = timed(lambda: opt(p), 5 if b < 256 else 2)
        out[f"ms_per_problem_batch{b}"] = round(statistics.median(ts) * 1e3 / b, 3)
    p64 = take(prob, slice(0, 64))
    term = p64.term.clone().requires_grad_(True)

    def fwd_bwd():
        s = opt(PlanningProblem(p64.init, term, p64.obstacles, p64.obstacle_mask, p64.lane, p64.limits))
        (s.x[:, -1].sum() + s.max_violation.sum()).backward()

    out["fwd_bwd_ms_batch64"] = round(statistics.median(timed(fwd_bwd, 3)) * 1e3, 1)
    sol = opt(p64)
    viol = sol.max_violation.numpy()
    out["torch_share_violation_le_0p05_batch64"] = round(float((viol <= 0.05).mean()), 3)
    guess = opt(p64, iterations=0).coeffs.numpy()
    for curv in (True, False):
        ip = IpoptSolver(cfg, curvature=curv)
        times, ratios, ip_viol, t_viol, ok = [], [], [], [], 0
        for i in range(N_IPOPT):
            args = [getattr(p64, k)[i].numpy() for k in ("init", "term", "obstacles", "obstacle_mask", "lane", "limits")]
            r = ip.solve(*args, guess[i])
            times.append(r.seconds)
            if not r.ok:
                continue
            ok += 1
            ev = opt.evaluate(torch.as_tensor(r.xi)[None], take(p64, slice(i, i + 1)))
            ratios.append(float(sol.cost[i] / ev.cost[0]))
            ip_viol.append(float(ev.max_violation[0]))
            t_viol.append(float(viol[i]))
        key = "ipopt" if curv else "ipopt_no_curvature"
        out[f"{key}_ms_per_problem"] = round(statistics.median(times) * 1e3, 1)
        out[f"{key}_solved"] = f"{ok}/{N_IPOPT}"
        out[f"{key}_speed_ratio_batch64"] = round(out[f"{key}_ms_per_problem"] / out["ms_per_problem_batch64"], 1)
        out[f"{key}_cost_ratio_median"] = round(float(np.median(ratios)), 4) if ratios else None
        out[f"{key}_max_violation"] = round(max(ip_viol), 4) if ip_viol else None
        out[f"torch_max_violation_on_{key}_solved"] = round(max(t_viol), 4) if t_viol else None
    out["targets"] = {"speed_ratio_batch64": 100, "cost_ratio": 1.05, "batch1_ms": 5}
    from lego_drive.planner.neural import CHECKPOINT, evaluate_iterations, load

    if CHECKPOINT.is_file():
        model = load()
        neural = {"iterations": model.cfg.iterations}
        for b in (1, 64):
            p = take(prob, slice(0, b)).to(torch.float32)
            with torch.no_grad():
                ts = timed(lambda: model(p), 5)
            neural[f"ms_per_problem_batch{b}"] = round(statistics.median(ts) * 1e3 / b, 3)
        ev = evaluate_iterations(model)
        neural.update({k: ev[k] for k in ("target_share", "plain_iterations_to_target",
                                          "neural_iterations_to_target")})
        neural["share_within_0p05_by_iterations"] = {"plain": ev["plain"], "neural": ev["neural"]}
        out["neural_planner"] = neural
    emit("planner", **out)


if __name__ == "__main__":
    main()
