"""NeuralPlanner: an MLP that gives the optimizer its behavioural inputs, trained through it.

From the scene (ego state, the goal's terminal state, lane, limits and the obstacles, encoded
permutation-invariantly by a shared per-obstacle MLP and a masked max-pool) it predicts a
bounded correction of the terminal state p_term and a warm start xi~ for the optimizer, which
then runs a fixed, small number of unrolled iterations. Trained on
L = ||max(0, g)||_2 + w_goal ||(x, y)(T) - goal||^2 (+ a small prior on the correction), the
paper's L_planner and L_goal, with Adam (weight decay 5e-4) and polynomial learning-rate decay.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from lego_drive.planner.optimizer import OptimizerConfig, PlanningProblem, Solution, TrajectoryOptimizer
from lego_drive.planner.scenes import random_scenes

CHECKPOINT = Path(__file__).resolve().parents[1] / "models" / "neural_planner.pt"


@dataclass(frozen=True)
class NeuralPlannerConfig:
    hidden: int = 128
    obstacle_features: int = 64
    iterations: int = 30  # unrolled optimizer iterations after the learned warm start
    term_scale_m: float = 3.0  # largest correction of the terminal position
    term_speed_scale_mps: float = 2.0


class NeuralPlanner(nn.Module):
    def __init__(self, config: NeuralPlannerConfig = NeuralPlannerConfig(), opt_config: OptimizerConfig | None = None):
        super().__init__()
        self.cfg = config
        self.opt = TrajectoryOptimizer(opt_config or OptimizerConfig(), dtype=torch.float32)
        n = self.opt.n
        self.obstacle_net = nn.Sequential(nn.Linear(6, config.obstacle_features), nn.ReLU(),
                                          nn.Linear(config.obstacle_features, config.obstacle_features), nn.ReLU())
        ctx = 6 + 6 + 2 + 3 + config.obstacle_features
        self.trunk = nn.Sequential(nn.Linear(ctx, config.hidden), nn.ReLU(), nn.Linear(config.hidden, config.hidden),
                                   nn.ReLU())
        self.head_term = nn.Linear(config.hidden, 3)  # ds, dd at T and dv at T
        self.head_xi = nn.Linear(config.hidden, 2 * n)  # warm start, as a residual on the min-jerk start
        for head in (self.head_term, self.head_xi):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)

    def features(self, prob: PlanningProblem) -> torch.Tensor:
        ego_s = prob.init[:, 0:1]
        ob = prob.obstacles.clone()
        ob[..., 0] = ob[..., 0] - ego_s  # positions relative to the ego
        scale = torch.tensor([50.0, 5.0, 10.0, 3.0, 10.0, 3.0], dtype=ob.dtype)
        enc = self.obstacle_net(ob / scale)
        enc = torch.where(prob.obstacle_mask[..., None] > 0, enc, torch.full_like(enc, -1e4))
        pooled = enc.max(dim=1).values
        pooled = torch.where(prob.obstacle_mask.sum(1, keepdim=True) > 0, pooled, torch.zeros_like(pooled))
        init = prob.init.clone()
        init[:, 0] = 0.0
        term = prob.term.clone()
        term[:, 0] = term[:, 0] - ego_s[:, 0]
        s6 = torch.tensor([50.0, 5.0, 10.0, 3.0, 3.0, 3.0], dtype=ob.dtype)
        return torch.cat([init / s6, term / s6, prob.lane / 5.0, prob.limits / torch.tensor([20.0, 5.0, 0.5]),
                          pooled], dim=1)

    def behavioural_inputs(self, prob: PlanningProblem) -> tuple[PlanningProblem, torch.Tensor]:
        h = self.trunk(self.features(prob))
        dt = torch.tanh(self.head_term(h))
        term = prob.term.clone()
        term[:, 0] = term[:, 0] + self.cfg.term_scale_m * dt[:, 0]
        term[:, 1] = term[:, 1] + 0.5 * self.cfg.term_scale_m * dt[:, 1]
        term[:, 2] = torch.clamp(term[:, 2] + self.cfg.term_speed_scale_mps * dt[:, 2], min=0.0)
        improved = PlanningProblem(prob.init, term, prob.obstacles, prob.obstacle_mask, prob.lane, prob.limits)
        start = self.opt(improved, iterations=0).coeffs  # min-jerk under the improved p_term
        xi0 = start + self.head_xi(h).view_as(start)
        return improved, xi0

    def forward(self, prob: PlanningProblem, iterations: int | None = None) -> Solution:
        prob = prob.to(torch.float32)
        improved, xi0 = self.behavioural_inputs(prob)
        return self.opt(improved, iterations=self.cfg.iterations if iterations is None else iterations, init_xi=xi0)

    def loss(self, prob: PlanningProblem, goal_weight: float = 0.05, imitation_weight: float = 0.0
             ) -> tuple[torch.Tensor, dict]:
        """L_planner + w_goal L_goal; optionally + w_imit ||P (xi~ - xi*)||^2 / N, the warm start
        against the plain optimizer's converged solution (amortising the iterations)."""
        prob = prob.to(torch.float32)
        improved, xi0 = self.behavioural_inputs(prob)
        sol = self.opt(improved, iterations=self.cfg.iterations, init_xi=xi0)
        l_planner = self.opt.violation_norm(sol.coeffs, prob).mean()
        end = torch.stack([sol.x[:, -1], sol.y[:, -1]], dim=1)
        l_goal = ((end - prob.term[:, :2]) ** 2).sum(dim=1).mean()
        loss = l_planner + goal_weight * l_goal
        parts = {"planner": float(l_planner.detach()), "goal": float(l_goal.detach())}
        if imitation_weight > 0:
            with torch.no_grad():
                target = self.opt(_detach(improved),
                                  iterations=IMITATION_ITERATIONS).coeffs
            l_imit = (((xi0 - target) @ self.opt.P.T) ** 2).mean()
            loss = loss + imitation_weight * l_imit
            parts["imitation"] = float(l_imit.detach())
        return loss, parts


IMITATION_ITERATIONS = 150


def _detach(prob: PlanningProblem) -> PlanningProblem:
    return PlanningProblem(*(getattr(prob, k).detach() for k in ("init", "term", "obstacles", "obstacle_mask",
                                                                 "lane", "limits")))


def data_hash(seed: int, n: int) -> str:
    prob, _ = random_scenes(n, seed=seed, dtype=torch.float32)
    h = hashlib.sha256()
    for k in ("init", "term", "obstacles", "obstacle_mask", "lane", "limits"):
        h.update(getattr(prob, k).numpy().tobytes())
    return h.hexdigest()[:16]


def train(steps: int = 300, batch: int = 32, lr: float = 1e-3, seed: int = 0, out: Path = CHECKPOINT,
          progress: bool = True, imitation_weight: float = 0.0, config: NeuralPlannerConfig = NeuralPlannerConfig()
          ) -> dict:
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
        loss, parts = model.loss(prob, imitation_weight=imitation_weight)
        optim.zero_grad()
        loss.backward()
        optim.step()
        sched.step()
        history.append(parts)
        if bar:
            bar.set_postfix(loss=f"{float(loss):.3f}")
            bar.update()
    if bar:
        bar.close()
    metrics = evaluate_iterations(model)
    metrics["train_seconds"] = round(time.perf_counter() - t0, 1)
    metrics["final_loss"] = history[-1]
    ckpt = {"state_dict": model.state_dict(), "config": asdict(model.cfg), "optimizer_config": asdict(model.opt.cfg),
            "train": {"steps": steps, "batch": batch, "lr": lr, "seed": seed, "imitation_weight": imitation_weight,
                      "validation_data_hash": data_hash(VALIDATION_SEED, VALIDATION_N)},
            "metrics": json.loads(json.dumps(metrics))}
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ckpt, out)
    return metrics


def load(path: Path = CHECKPOINT) -> NeuralPlanner:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    opt_cfg = dict(ckpt["optimizer_config"])
    opt_cfg["partial_indices"] = tuple(opt_cfg.get("partial_indices", ()))
    model = NeuralPlanner(NeuralPlannerConfig(**ckpt["config"]), OptimizerConfig(**opt_cfg))
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model


VALIDATION_SEED, VALIDATION_N = 12345, 200
COUNTS = (5, 10, 20, 30, 50, 80, 150)


@torch.no_grad()
def evaluate_iterations(model: NeuralPlanner, n: int = VALIDATION_N, seed: int = VALIDATION_SEED,
                        tol: float = 0.05) -> dict:
    """Share of validation scenes within `tol` after k iterations: plain optimizer vs NeuralPlanner."""
    prob, _ = random_scenes(n, seed=seed, dtype=torch.float32)
    plain = TrajectoryOptimizer(model.opt.cfg, dtype=torch.float32)
    out = {"tolerance": tol, "scenes": n, "plain": {}, "neural": {}}
    for k in COUNTS:
        out["plain"][k] = round(float((plain(prob, iterations=k).max_violation <= tol).float().mean()), 3)
        out["neural"][k] = round(float((model(prob, iterations=k).max_violation <= tol).float().mean()), 3)
    best = max(out["plain"].values())
    out["target_share"] = best
    out["plain_iterations_to_target"] = min(k for k in COUNTS if out["plain"][k] >= best)
    reach = [k for k in COUNTS if out["neural"][k] >= best]
    out["neural_iterations_to_target"] = min(reach) if reach else None
    return out
