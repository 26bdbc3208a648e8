"""Planner speed and quality against IPOPT on the same seeded scenes, one thread.

Three configurations of the torch layer, all at the default iteration count:
- `eager_f64`: plain eager torch in float64 (the reference, what the tests check);
- `compiled_f32`: blocks of iterations fused with torch.compile, float32 (what you would deploy;
  compilation happens once before timing and is reported as compile_s);
- `eager_f64_polar`: the polar form's radial collision step instead of the nearest point, the
  iteration of Shrestha et al. (see docs/planner.md for why it stops short of IPOPT's cost).
For each: ms per problem at batch 1, 16, 64, 256, share of 200 seeded scenes within 0.05, and, on
the scenes IPOPT solves, the cost ratio (torch / IPOPT) and torch's max violation. IPOPT (CasADi
SX, warm-started from the same minimum-jerk guess, 1 thread) ms per scene, with and without
the curvature rows; forward + backward ms at batch 64; the NeuralPlanner's iteration counts.
"""
from __future__ import annotations

import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread, timed  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lego_drive.planner import OptimizerConfig, PlanningProblem, TrajectoryOptimizer  # noqa: E402
from lego_drive.planner.reference import IpoptSolver  # noqa: E402
from lego_drive.planner.scenes import random_scenes  # noqa: E402

N_IPOPT = 16


def speed(opt: TrajectoryOptimizer, prob: PlanningProblem, dtype) -> dict:
    out = {}
    with torch.no_grad():
        for b in (1, 16, 64, 256):
            p = prob.take(slice(0, b)).to(dtype)
            opt(p)  # warm-up (and compilation)
            ts = timed(lambda: opt(p), 7 if b < 256 else 3)
            out[f"ms_per_problem_batch{b}"] = round(statistics.median(ts) * 1e3 / b, 3)
    return out


def main() -> None:
    single_thread()
    cfg = OptimizerConfig()
    prob, _ = random_scenes(256, seed=11)
    scenes200, _ = random_scenes(200, seed=0)
    p64 = prob.take(slice(0, 64))
    configs = {"eager_f64": (TrajectoryOptimizer(cfg), torch.float64),
               "compiled_f32": (TrajectoryOptimizer(cfg, dtype=torch.float32, compile=True), torch.float32),
               "eager_f64_polar": (TrajectoryOptimizer(replace(cfg, collision_projection="polar")), torch.float64)}
    out = {"iterations": cfg.iterations}
    sols = {}
    for name, (opt, dtype) in configs.items():
        t0 = time.perf_counter()
        with torch.no_grad():
            opt(prob.take(slice(0, 2)).to(dtype))
        res = {"compile_s": round(time.perf_counter() - t0, 1)} if opt.compiled else {}
        res.update(speed(opt, prob, dtype))
        with torch.no_grad():
            v = opt(scenes200.to(dtype)).max_violation
            sols[name] = opt(p64.to(dtype))
        res["share_within_0p05_200_scenes"] = round(float((v <= 0.05).double().mean()), 3)
        out[name] = res

    eager = configs["eager_f64"][0]
    term = p64.term.clone().requires_grad_(True)

    def fwd_bwd():
        s = eager(PlanningProblem(p64.init, term, p64.obstacles, p64.obstacle_mask, p64.lane, p64.limits))
        (s.x[:, -1].sum() + s.max_violation.sum()).backward()

    out["fwd_bwd_ms_batch64_eager_f64"] = round(statistics.median(timed(fwd_bwd, 3)) * 1e3, 1)

    guess = eager(p64, iterations=0).coeffs.detach().numpy()
    for curv in (True, False):
        ip = IpoptSolver(cfg, curvature=curv)
        times, ip_viol, ok = [], [], []
        ratios = {name: [] for name in sols}
        t_viol = {name: [] for name in sols}
        for i in range(N_IPOPT):
            r = ip.solve(*(x[i].numpy() for x in p64.tensors()), guess[i])
            times.append(r.seconds)
            if not r.ok:
                continue
            ok.append(i)
            ev = eager.evaluate(torch.as_tensor(r.xi)[None], p64.take(i))
            ip_viol.append(float(ev.max_violation[0]))
            for name, s in sols.items():
                ratios[name].append(float(s.cost[i]) / float(ev.cost[0]))
                t_viol[name].append(float(s.max_violation[i]))
        key = "ipopt" if curv else "ipopt_no_curvature"
        ms = round(statistics.median(times) * 1e3, 1)
        res = {"ms_per_problem": ms, "solved": f"{len(ok)}/{N_IPOPT}",
               "max_violation": round(max(ip_viol), 4) if ip_viol else None}
        for name in sols:
            res[f"{name}_speed_ratio_batch64"] = round(ms / out[name]["ms_per_problem_batch64"], 1)
            res[f"{name}_cost_ratio_median"] = round(float(np.median(ratios[name])), 4) if ok else None
            res[f"{name}_cost_ratio_max"] = round(float(np.max(ratios[name])), 4) if ok else None
            res[f"{name}_max_violation"] = round(max(t_viol[name]), 4) if ok else None
        out[key] = res
    out["targets"] = {"speed_ratio_batch64": 100, "cost_ratio": 1.05, "batch1_ms": 5, "share_within_0p05": 0.95}

    from lego_drive.planner.neural import CHECKPOINT, evaluate_iterations, load

    if CHECKPOINT.is_file():
        model = load()
        neural = {"iterations": model.cfg.iterations}
        for b in (1, 64):
            p = prob.take(slice(0, b)).to(torch.float32)
            with torch.no_grad():
                ts = timed(lambda: model(p), 5)
            neural[f"ms_per_problem_batch{b}"] = round(statistics.median(ts) * 1e3 / b, 3)
        ev = evaluate_iterations(model)
        neural.update({k: v for k, v in ev.items() if k not in ("plain", "neural", "tolerance", "scenes")})
        neural["share_within_0p05_by_iterations"] = {"plain": ev["plain"], "neural": ev["neural"]}
        out["neural_planner"] = neural
    emit("planner", **out)


if __name__ == "__main__":
    main()
