"""LeGo-Drive: the goal network, pixel -> ego frame, and the (neural) planner on the ego lane's Frenet frame.

Everything between the goal pixel and the trajectory is differentiable, so E2E training can
move the goal: pixel -> ground point through the camera (a ray onto z = 0) -> Frenet (s, d)
on the ego lane (projection onto its polyline) -> terminal state p_term -> NeuralPlanner ->
trajectory. The optimizer plans the rear axle; the goal is where the body centre should
end, `CENTRE_OFFSET_M` ahead of it along the lane.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from lego_drive.data.dataset import LANE_S_M
from lego_drive.goal_net import GoalNet
from lego_drive.planner import OptimizerConfig, PlanningProblem, TrajectoryOptimizer
from lego_drive.planner.neural import NeuralPlanner
from lego_protocol.ego import EGO_BODY
from lego_protocol.messages import PLAN_HORIZON_S

CENTRE_OFFSET_M = EGO_BODY.centre_offset_m  # rear axle to body centre of the ego
MAX_GOAL_RANGE_M = 80.0  # a ray at or above the horizon is clamped to this distance
V_MAX_MPS, A_MAX_MPS2, KAPPA_MAX = 16.0, 4.0, 0.25
LANE_MARGIN_M = 0.3  # kept between the car's side and the road's bounds
HALF_WIDTH_M = EGO_BODY.width_m / 2 + LANE_MARGIN_M


def pixel_to_ground(px: torch.Tensor, K: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """(B, 2) pixels -> (B, 2) ego-frame ground points (z = 0); differentiable, clamped near the horizon."""
    fx, fy, cx, cy = K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]
    ray_cam = torch.stack([(px[:, 0] - cx) / fx, (px[:, 1] - cy) / fy, torch.ones_like(cx)], dim=1)
    R, t = T[:, :3, :3], T[:, :3, 3]
    origin = -(R.transpose(1, 2) @ t[:, :, None])[:, :, 0]
    ray = (R.transpose(1, 2) @ ray_cam[:, :, None])[:, :, 0]
    # the ray must point down: below the horizon dz < 0; clamp so that the range stays bounded
    dz_min = origin[:, 2] / MAX_GOAL_RANGE_M
    dz = torch.minimum(ray[:, 2], -dz_min * ray[:, :2].norm(dim=1))
    lam = -origin[:, 2] / dz
    return origin[:, :2] + lam[:, None] * ray[:, :2]


def to_frenet(poly: torch.Tensor, pts: torch.Tensor, s_vertices: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, N, 2) polylines with arc lengths `s_vertices` (N,), (B, 2) points -> s, d (B,), d to the left."""
    a, b = poly[:, :-1], poly[:, 1:]
    ab = b - a
    L2 = (ab * ab).sum(-1).clamp(min=1e-9)
    t = ((pts[:, None] - a) * ab).sum(-1) / L2
    last = t.shape[1] - 1
    lo = torch.zeros_like(t)
    lo[:, 0] = -1e9  # the first and last segments extend beyond the ends
    hi = torch.ones_like(t)
    hi[:, last] = 1e9
    tc = torch.minimum(torch.maximum(t, lo), hi)
    foot = a + tc[..., None] * ab
    k = ((pts[:, None] - foot) ** 2).sum(-1).argmin(dim=1)
    idx = torch.arange(len(pts))
    seg = torch.sqrt(L2[idx, k])
    s = s_vertices[k] + tc[idx, k] * (s_vertices[k + 1] - s_vertices[k])
    rel = pts - a[idx, k]
    d = (ab[idx, k, 0] * rel[:, 1] - ab[idx, k, 1] * rel[:, 0]) / seg
    return s, d


def lane_heading(poly: torch.Tensor, s: torch.Tensor, s_vertices: torch.Tensor) -> torch.Tensor:
    k = torch.clamp(torch.searchsorted(s_vertices, s.detach().contiguous()) - 1, 0, len(s_vertices) - 2)
    idx = torch.arange(len(s))
    ab = poly[idx, k + 1] - poly[idx, k]
    return torch.atan2(ab[:, 1], ab[:, 0])


def to_cartesian(poly: torch.Tensor, s: torch.Tensor, d: torch.Tensor, s_vertices: torch.Tensor) -> torch.Tensor:
    """(B, N, 2) polylines, (B, M) s and d -> (B, M, 2) ego-frame points (straight on beyond the ends)."""
    B, M = s.shape
    k = torch.clamp(torch.searchsorted(s_vertices, s.detach().contiguous()) - 1, 0, len(s_vertices) - 2)
    bi = torch.arange(B)[:, None].expand(B, M)
    a, b = poly[bi, k], poly[bi, k + 1]
    u = (s - s_vertices[k]) / (s_vertices[k + 1] - s_vertices[k])
    ab = b - a
    n = torch.stack([-ab[..., 1], ab[..., 0]], dim=-1) / ab.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    return a + u[..., None] * ab + d[..., None] * n


def build_problem(batch: dict, goal_ego: torch.Tensor, stops: torch.Tensor, horizon_s: float = PLAN_HORIZON_S,
                  max_obstacles: int = 5) -> tuple[PlanningProblem, torch.Tensor]:
    """The planning problem of each sample for a goal (B, 2) in the ego frame; also the goal's (s, d)."""
    poly = batch["lanes"][:, 0].float()
    S = torch.as_tensor(LANE_S_M, dtype=poly.dtype)
    B = poly.shape[0]
    s0, d0 = to_frenet(poly, torch.zeros(B, 2), S)
    h0 = lane_heading(poly, s0, S)
    v0 = batch["ego_speed_mps"].float()
    init = torch.stack([s0, d0, v0 * torch.cos(h0), -v0 * torch.sin(h0), torch.zeros_like(v0), torch.zeros_like(v0)], 1)
    sg, dg = to_frenet(poly, goal_ego, S)
    vmax = torch.clamp(v0 + 1.0, min=V_MAX_MPS)
    travel = torch.clamp(sg - CENTRE_OFFSET_M - s0, min=0.0)
    v_pass = torch.minimum(torch.clamp(2.0 * travel / horizon_s - v0, min=0.0), vmax)
    v_term = torch.where(stops, torch.zeros_like(v_pass), v_pass)
    zero = torch.zeros_like(sg)
    term = torch.stack([sg - CENTRE_OFFSET_M, dg, v_term, zero, zero, zero], 1)
    ob = batch["obstacles"].float()[:, :max_obstacles]
    mask = batch["obstacles_valid"].float()[:, :max_obstacles]
    K = ob.shape[1]
    so, do = to_frenet(poly.repeat_interleave(K, 0), ob[..., :2].reshape(-1, 2), S)
    ho = lane_heading(poly.repeat_interleave(K, 0), so, S)
    vx, vy = ob[..., 3].reshape(-1), ob[..., 4].reshape(-1)
    vs = vx * torch.cos(ho) + vy * torch.sin(ho)
    vd = -vx * torch.sin(ho) + vy * torch.cos(ho)
    obst = torch.stack([so, do, vs, vd, ob[..., 5].reshape(-1), ob[..., 6].reshape(-1)], 1).view(B, K, 6)
    road = batch["road_m"].float()
    lane = torch.stack([torch.minimum(torch.minimum(road[:, 0], d0 - HALF_WIDTH_M), dg.detach() - HALF_WIDTH_M),
                        torch.maximum(torch.maximum(road[:, 1], d0 + HALF_WIDTH_M), dg.detach() + HALF_WIDTH_M)], 1)
    limits = torch.stack([vmax, torch.full_like(vmax, A_MAX_MPS2), torch.full_like(vmax, KAPPA_MAX)], 1)
    return PlanningProblem(init, term, obst, mask, lane, limits), torch.stack([sg, dg], 1)


@dataclass
class ModelOutput:
    goal_px: torch.Tensor  # (B, 2) at the working resolution
    goal_ego: torch.Tensor  # (B, 2) m, where the body centre should end
    mask_logits: torch.Tensor
    heat_logits: torch.Tensor
    problem: PlanningProblem | None = None
    goal_sd: torch.Tensor | None = None
    trajectory_sd: torch.Tensor | None = None  # (B, N, 2) rear axle in the Frenet frame
    end_sd: torch.Tensor | None = None  # (B, 2) body centre at the end
    violation: torch.Tensor | None = None  # (B,) ||max(0, g)||_2
    solution: object = None
    presence_logit: torch.Tensor | None = None  # (B,) the frame shows what the words name (GoalNetConfig.presence_head)
    absent_presence_logit: torch.Tensor | None = None  # (A,) the same for the absent commands given beside the batch


class LeGoDrive(nn.Module):
    """Goal network + planner. `planner` is a NeuralPlanner (Decoupled, E2E) or None: the plain optimizer
    (the cascade), fed the goal as it is."""

    def __init__(self, goal_net: GoalNet, planner: NeuralPlanner | None, goal_from: str = "heatmap",
                 plain_iterations: int = 50):
        super().__init__()
        if goal_from not in ("heatmap", "mask_centroid"):
            raise ValueError(f"goal_from must be 'heatmap' or 'mask_centroid', not {goal_from!r}")
        self.goal_net, self.planner, self.goal_from = goal_net, planner, goal_from
        # E2E: the most one sample's planner gradient may weigh on its goal pixel (per pixel, before the
        # batch mean); None leaves it unclipped. See train.TrainConfig.e2e_px_grad_clip.
        self.planner_px_grad_max: float | None = None
        self.plain = TrajectoryOptimizer(OptimizerConfig(iterations=plain_iterations), dtype=torch.float32)

    def goal_pixel(self, out: dict) -> torch.Tensor:
        if self.goal_from == "heatmap":
            return out["goal_px"]
        return mask_centroid(out["mask_logits"], self.goal_net.cfg.mask_threshold,
                             self.goal_net.cfg.width_px // out["mask_logits"].shape[3])

    def forward(self, batch: dict, text_emb: torch.Tensor, plan: bool = True, absent=None) -> ModelOutput:
        """The goal network on the batch, and the planner to its goals if `plan`. `absent` (images,
        embeddings of absent commands, training only) runs through the goal network in the same batch,
        so that BatchNorm's statistics cannot tell them apart; only their presence logits come out."""
        absent_presence = None
        if absent is None:
            out = self.goal_net(batch["image"], text_emb)
        else:
            n = len(text_emb)
            both = self.goal_net(torch.cat([batch["image"], absent[0]]), torch.cat([text_emb, absent[1]]))
            absent_presence = both["presence_logit"][n:]
            out = {k: v[:n] for k, v in both.items()}
        px = self.goal_pixel(out)
        px_plan = px
        if self.training and self.planner_px_grad_max and px.requires_grad:
            px_plan = clip_row_grad(px, self.planner_px_grad_max / len(px))
        goal = pixel_to_ground(px_plan, batch["K"].float(), batch["T_cam_from_ego"].float())
        res = ModelOutput(px, goal, out["mask_logits"], out["heat_logits"], presence_logit=out.get("presence_logit"),
                          absent_presence_logit=absent_presence)
        if not plan:
            return res
        prob, goal_sd = build_problem(batch, goal, torch.as_tensor(batch["stops"]))
        if self.planner is not None:
            sol = self.planner(prob, gate=not self.training)
            opt = self.planner.opt
        else:
            sol = self.plain(prob)
            opt = self.plain
        res.problem, res.goal_sd, res.solution = prob, goal_sd, sol
        res.trajectory_sd = torch.stack([sol.x, sol.y], dim=2)
        res.end_sd = torch.stack([sol.x[:, -1] + CENTRE_OFFSET_M, sol.y[:, -1]], dim=1)
        res.violation = opt.violation_norm(sol.coeffs, prob)
        return res


class _RowGradClip(torch.autograd.Function):
    """Identity forward; backward clips the gradient of each row (sample) to a norm of at most `max_norm`."""

    @staticmethod
    def forward(ctx, x, max_norm: float):
        ctx.max_norm = max_norm
        return x.view_as(x)

    @staticmethod
    def backward(ctx, g):
        n = g.norm(dim=1, keepdim=True)
        return g * torch.clamp(ctx.max_norm / n.clamp(min=1e-12), max=1.0), None


def clip_row_grad(x: torch.Tensor, max_norm: float) -> torch.Tensor:
    return _RowGradClip.apply(x, max_norm)


SEEN_CONFIDENCE = 0.4  # from here the learned agent takes a frame as showing the goal (its min_confidence)


def goal_confidence(mask_logits: torch.Tensor, presence_logit: torch.Tensor | None) -> torch.Tensor:
    """(B,) how sure the goal network is that the frame shows what the words name: its presence
    head's probability, or, for a network without one, the mask's peak probability."""
    if presence_logit is not None:
        return presence_logit.sigmoid()
    return mask_logits.flatten(1).max(1).values.sigmoid()


def mask_centroid(mask_logits: torch.Tensor, threshold: float, stride: int) -> torch.Tensor:
    """(B, 2) pixel centroid of the thresholded mask (the probability-weighted one where it is empty)."""
    p = torch.sigmoid(mask_logits[:, 0])
    w = torch.where(p > threshold, p, torch.zeros_like(p))
    w = torch.where(w.flatten(1).sum(1)[:, None, None] > 0, w, p)
    h, wd = p.shape[1:]
    us = (torch.arange(wd, dtype=p.dtype) + 0.5) * stride - 0.5
    vs = (torch.arange(h, dtype=p.dtype) + 0.5) * stride - 0.5
    tot = w.flatten(1).sum(1).clamp(min=1e-9)
    return torch.stack([(w.sum(1) * us).sum(1) / tot, (w.sum(2) * vs).sum(1) / tot], dim=1)
