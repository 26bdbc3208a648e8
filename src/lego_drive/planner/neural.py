"""NeuralPlanner: an MLP that gives the optimizer its behavioural inputs, trained through it.

From the scene (ego state, the goal's terminal state, lane, limits and the obstacles, encoded
permutation-invariantly by a shared per-obstacle MLP and a masked max-pool) it predicts a
bounded correction of the terminal state p_term, a warm start xi~ and the initial scaled duals
(as the official code predicts its multipliers; per obstacle, as smooth curves) for the
optimizer, which then runs a fixed, small number of unrolled iterations. Trained on
L = ||max(0, g)||_2 + w_goal ||(x, y)(T) - goal||^2 (+ a small prior on the correction), the
paper's L_planner and L_goal, with Adam (weight decay 5e-4) and polynomial learning-rate decay.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from lego_drive.planner.optimizer import OptimizerConfig, PlanningProblem, Solution, TrajectoryOptimizer
from lego_drive.planner.scenes import random_scenes

CHECKPOINT = Path(__file__).resolve().parents[1] / "models" / "neural_planner.pt"
GATE_VIOLATION = 1e-3  # a start that violates no constraint by more than this is left alone


@dataclass(frozen=True)
class NeuralPlannerConfig:
    hidden: int = 128
    obstacle_features: int = 64
    iterations: int = 5  # unrolled optimizer iterations after the learned warm start (trained at this count)
    term_scale_m: float = 3.0  # largest correction of the terminal position
    term_speed_scale_mps: float = 2.0
    # the collision step of the layer it is trained through: the polar form's radial step learns
    # faster at 5 iterations than the nearest point, whose side flips for samples deep inside an
    # obstacle (measured in docs/planner.md)
    collision_projection: str = "polar"


class NeuralPlanner(nn.Module):
    def __init__(self, config: NeuralPlannerConfig = NeuralPlannerConfig(), opt_config: OptimizerConfig | None = None):
        super().__init__()
        self.cfg = config
        opt_config = opt_config or OptimizerConfig(collision_projection=config.collision_projection)
        self.opt = TrajectoryOptimizer(opt_config, dtype=torch.float32)
        n = self.opt.n
        self.obstacle_net = nn.Sequential(nn.Linear(6, config.obstacle_features), nn.ReLU(),
                                          nn.Linear(config.obstacle_features, config.obstacle_features), nn.ReLU())
        ctx = 6 + 6 + 2 + 3 + config.obstacle_features
        self.trunk = nn.Sequential(nn.Linear(ctx, config.hidden), nn.ReLU(), nn.Linear(config.hidden, config.hidden),
                                   nn.ReLU())
        self.head_term = nn.Linear(config.hidden, 3)  # ds, dd at T and dv at T
        self.head_xi = nn.Linear(config.hidden, 2 * n)  # warm start, as a residual on the min-jerk start
        # initial scaled duals as smooth curves (Bernstein coefficients): per obstacle from its own
        # encoding and the scene's (permutation-equivariant), and for speed, acceleration and lane
        self.head_dual_obstacle = nn.Sequential(nn.Linear(config.obstacle_features + config.hidden, config.hidden),
                                                nn.ReLU(), nn.Linear(config.hidden, 2 * n))
        self.head_dual_rest = nn.Linear(config.hidden, 5 * n)
        for head in (self.head_term, self.head_xi, self.head_dual_obstacle[-1], self.head_dual_rest):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)

    def features(self, prob: PlanningProblem) -> torch.Tensor:
        return self._encode(prob)[0]

    def _encode(self, prob: PlanningProblem) -> tuple[torch.Tensor, torch.Tensor]:
        """(scene features (B, F), per-obstacle encodings (B, K, E))."""
        ego_s = prob.init[:, 0:1]
        ob = prob.obstacles.clone()
        ob[..., 0] = ob[..., 0] - ego_s  # positions relative to the ego
        scale = torch.tensor([50.0, 5.0, 10.0, 3.0, 10.0, 3.0], dtype=ob.dtype)
        per_obstacle = self.obstacle_net(ob / scale)
        enc = torch.where(prob.obstacle_mask[..., None] > 0, per_obstacle, torch.full_like(per_obstacle, -1e4))
        pooled = enc.max(dim=1).values
        pooled = torch.where(prob.obstacle_mask.sum(1, keepdim=True) > 0, pooled, torch.zeros_like(pooled))
        init = prob.init.clone()
        init[:, 0] = 0.0
        term = prob.term.clone()
        term[:, 0] = term[:, 0] - ego_s[:, 0]
        s6 = torch.tensor([50.0, 5.0, 10.0, 3.0, 3.0, 3.0], dtype=ob.dtype)
        return torch.cat([init / s6, term / s6, prob.lane / 5.0, prob.limits / torch.tensor([20.0, 5.0, 0.5]),
                          pooled], dim=1), per_obstacle

    def behavioural_inputs(self, prob: PlanningProblem, gate: bool = True
                           ) -> tuple[PlanningProblem, torch.Tensor, torch.Tensor]:
        """(problem with the corrected p_term, warm start xi~ (B, 2, n), initial duals (B, dual_size)).

        With `gate`, problems whose minimum-jerk start already meets every constraint pass through
        unchanged: that start is then the optimum (the inequalities are inactive), and the network
        only acts where there is something to correct. Training runs ungated, on every scene."""
        feats, per_obstacle = self._encode(prob)
        h = self.trunk(feats)
        act = torch.ones_like(prob.term[:, :1])
        if gate:
            with torch.no_grad():
                act = (self.opt(prob, iterations=0).max_violation > GATE_VIOLATION)[:, None].to(act.dtype)
        dt = torch.tanh(self.head_term(h)) * act
        term = prob.term.clone()
        term[:, 0] = term[:, 0] + self.cfg.term_scale_m * dt[:, 0]
        term[:, 1] = term[:, 1] + 0.5 * self.cfg.term_scale_m * dt[:, 1]
        term[:, 2] = torch.clamp(term[:, 2] + self.cfg.term_speed_scale_mps * dt[:, 2], min=0.0)
        improved = PlanningProblem(prob.init, term, prob.obstacles, prob.obstacle_mask, prob.lane, prob.limits)
        start = self.opt(improved, iterations=0).coeffs  # min-jerk under the improved p_term
        xi0 = start + self.head_xi(h).view_as(start) * act[:, :, None]
        B, K = prob.obstacle_mask.shape
        n, P = self.opt.n, self.opt.P
        c_o = self.head_dual_obstacle(torch.cat([per_obstacle, h[:, None].expand(B, K, h.shape[1])], dim=2))
        w_o = (c_o.view(B, K, 2, n) @ P.T) * prob.obstacle_mask[:, :, None, None]
        w_rest = self.head_dual_rest(h).view(B, 5, n) @ P.T
        duals = self.opt.pack_duals(w_o, w_rest[:, 0:2], w_rest[:, 2:4], w_rest[:, 4]) * act
        return improved, xi0, duals

    def forward(self, prob: PlanningProblem, iterations: int | None = None, trace: bool = False,
                gate: bool = True) -> Solution:
        prob = prob.to(torch.float32)
        improved, xi0, duals = self.behavioural_inputs(prob, gate)
        return self.opt(improved, iterations=self.cfg.iterations if iterations is None else iterations, init_xi=xi0,
                        init_duals=duals, trace=trace)

    def loss(self, prob: PlanningProblem, goal_weight: float = 0.05) -> tuple[torch.Tensor, dict]:
        prob = prob.to(torch.float32)
        sol = self(prob, gate=False)
        l_planner = self.opt.violation_norm(sol.coeffs, prob).mean()
        end = torch.stack([sol.x[:, -1], sol.y[:, -1]], dim=1)
        l_goal = ((end - prob.term[:, :2]) ** 2).sum(dim=1).mean()
        return l_planner + goal_weight * l_goal, {"planner": float(l_planner.detach()), "goal": float(l_goal.detach())}


def data_hash(seed: int, n: int) -> str:
    prob, _ = random_scenes(n, seed=seed, dtype=torch.float32)
    h = hashlib.sha256()
    for x in prob.tensors():
        h.update(x.numpy().tobytes())
    return h.hexdigest()[:16]


def train(steps: int = 1500, batch: int = 32, lr: float = 1e-3, seed: int = 0, out: Path = CHECKPOINT,
          progress: bool = True, config: NeuralPlannerConfig = NeuralPlannerConfig()) -> dict:
    """Train on freshly sampled seeded scenes; save a checkpoint with config, data hash and metrics."""
    torch.manual_seed(seed)
    model = NeuralPlanner(config)
    optim = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=5e-4)
    sched = torch.optim.lr_scheduler.PolynomialLR(optim, total_iters=steps, power=0.9)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="neural planner", unit="step")
    t0 = time.perf_counter()
    history = []
    for step in range(steps):
        prob, _ = random_scenes(batch, seed=seed * 100_000 + step, dtype=torch.float32)
        loss, parts = model.loss(prob)
        optim.zero_grad()
        loss.backward()
        optim.step()
        sched.step()
        history.append(parts)
        if bar:
            bar.set_postfix(loss=f"{float(loss.detach()):.3f}")
            bar.update()
    if bar:
        bar.close()
    metrics = evaluate_iterations(model)
    metrics["train_seconds"] = round(time.perf_counter() - t0, 1)
    metrics["final_loss"] = history[-1]
    ckpt = {"state_dict": model.state_dict(), "config": asdict(model.cfg), "optimizer_config": asdict(model.opt.cfg),
            "train": {"steps": steps, "batch": batch, "lr": lr, "seed": seed,
                      "validation_data_hash": data_hash(VALIDATION_SEED, VALIDATION_N)},
            "metrics": json.loads(json.dumps(metrics))}
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ckpt, out)
    return metrics


def load(path: Path = CHECKPOINT) -> NeuralPlanner:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    opt_cfg = dict(ckpt["optimizer_config"])
    opt_cfg["partial_indices"] = tuple(opt_cfg.get("partial_indices", ()))
    opt_cfg.setdefault("collision_projection", "polar")  # checkpoints from before the option were trained so
    model = NeuralPlanner(NeuralPlannerConfig(**ckpt["config"]), OptimizerConfig(**opt_cfg))
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model


VALIDATION_SEED, VALIDATION_N = 12345, 200
COUNTS = (5, 10, 20, 30, 50, 80, 150)
SHARES = (0.9, 0.95, 0.98, 0.99, 0.995)


@torch.no_grad()
def evaluate_iterations(model: NeuralPlanner, n: int = VALIDATION_N, seed: int = VALIDATION_SEED,
                        tol: float = 0.05, counts: tuple[int, ...] = COUNTS) -> dict:
    """Share of validation scenes within `tol` after k iterations, and per scene the iterations
    to converge: the NeuralPlanner against the plain optimizer with the same layer (a cold start),
    and against the default layer (`default_layer`) where the model's differs from it."""
    prob, _ = random_scenes(n, seed=seed, dtype=torch.float32)
    limit = max(counts)
    # one traced run per planner: the violation of every iterate, from which both the share at
    # each count and the per-scene convergence are read
    trace_plain = TrajectoryOptimizer(model.opt.cfg, dtype=torch.float32)(prob, iterations=limit,
                                                                           trace=True).violation_trace
    trace_neural = model(prob, iterations=limit, trace=True).violation_trace
    out = {"tolerance": tol, "scenes": n, "plain": _shares(trace_plain, counts, tol),
           "neural": _shares(trace_neural, counts, tol)}
    best = max(out["plain"].values())
    out["target_share"] = best
    out["plain_iterations_to_target"] = min(k for k in counts if out["plain"][k] >= best)
    reach = [k for k in counts if out["neural"][k] >= best]
    out["neural_iterations_to_target"] = min(reach) if reach else None
    # per scene: the iteration from which it stays within tol, over the scenes whose minimum-jerk
    # start violates a constraint (the others need no iteration from either)
    conv_plain = iterations_to_converge(trace_plain, tol)
    conv_neural = iterations_to_converge(trace_neural, tol)
    hard = conv_plain > 0
    out["scenes_needing_iterations"] = int(hard.sum())
    for name, conv in (("plain", conv_plain), ("neural", conv_neural)):
        out.update({f"{name}_{k}": v for k, v in _convergence_summary(conv[hard], limit).items()})
    out["neural_faster_scenes"] = int((conv_neural[hard] < conv_plain[hard]).sum())
    out["neural_slower_scenes"] = int((conv_neural[hard] > conv_plain[hard]).sum())
    # the same violation reached by the same share of scenes: iterations until that share of all
    # the scenes has converged (stays within tol), for each planner
    out["iterations_until_share_converged"] = {
        str(q): {"plain": _iterations_for_share(conv_plain, q, limit),
                 "neural": _iterations_for_share(conv_neural, q, limit)} for q in SHARES}
    default_cfg = OptimizerConfig()
    if model.opt.cfg != default_cfg:
        trace_ref = TrajectoryOptimizer(default_cfg, dtype=torch.float32)(prob, iterations=limit,
                                                                          trace=True).violation_trace
        conv_ref = iterations_to_converge(trace_ref, tol)
        out["default_layer"] = {
            "collision_projection": default_cfg.collision_projection,
            "plain": _shares(trace_ref, counts, tol),
            **{f"plain_{k}": v for k, v in _convergence_summary(conv_ref[hard], limit).items()},
            "neural_faster_scenes": int((conv_neural[hard] < conv_ref[hard]).sum()),
            "neural_slower_scenes": int((conv_neural[hard] > conv_ref[hard]).sum()),
            "plain_iterations_until_share_converged": {str(q): _iterations_for_share(conv_ref, q, limit)
                                                       for q in SHARES},
        }
    return out


def _shares(trace: torch.Tensor, counts: tuple[int, ...], tol: float) -> dict:
    """{k: share of scenes within tol after k iterations} from a (K + 1, B) violation trace."""
    return {k: round(float((trace[k] <= tol).float().mean()), 3) for k in counts}


def _iterations_for_share(conv: torch.Tensor, share: float, limit: int) -> int | None:
    """The fewest iterations after which `share` of the scenes have converged; None beyond `limit`."""
    k = int(torch.sort(conv).values[max(int(math.ceil(share * len(conv))) - 1, 0)])
    return k if k <= limit else None


def _convergence_summary(conv: torch.Tensor, limit: int) -> dict:
    c = conv.double()
    return {"mean_iterations_to_converge": round(float(c.mean()), 2),
            "median_iterations_to_converge": float(c.median()), "not_converged": int((conv > limit).sum())}


def iterations_to_converge(trace: torch.Tensor, tol: float) -> torch.Tensor:
    """(B,) from a (K + 1, B) violation trace: the first iteration from which every later iterate is
    within `tol`; K + 1 where the last one is not."""
    bad = trace > tol  # (K + 1, B)
    k_last = trace.shape[0]
    # index of the last bad iterate + 1, or 0 if none was bad
    idx = torch.arange(1, k_last + 1, device=trace.device)[:, None].expand_as(bad)
    return torch.where(bad, idx, torch.zeros_like(idx)).amax(dim=0)
