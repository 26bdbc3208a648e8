"""A batched, differentiable trajectory optimizer in the Frenet frame of the ego lane.

Variables: Bernstein coefficients xi = (c_x, c_y) of x(t) = s (along the lane) and y(t) = d
(to the left), t in [0, T]. Cost: sum of squared jerk. Equalities: position, velocity and
acceleration at t=0 and at t=T (the terminal state p_term), optionally some coefficients
fixed to a partial solution (A~ xi = xi~, rows of the identity). Inequalities, each written
as "F_b xi = e_b with e_b in a set" so that they can be met by projection:

- collision with K obstacles, ellipses moving at constant velocity (polar form):
  x - x_o(t) = a d cos(alpha), y - y_o(t) = b d sin(alpha), d >= 1;
- speed:        (x', y') = d_v (cos a_v, sin a_v), 0 <= d_v <= v_max, x' >= 0 (no reversing);
- acceleration and curvature: (x'', y'') = a_lon t^ + a_lat n^ (t^ along the velocity),
  |a| <= a_max, |a_lat| <= min(kappa_max (d_v^2 + V0^2), a_max), V0 = 1 m/s: a curvature bound
  that stays well-posed at standstill, where the lateral direction is undefined;
- lane bounds:  d_min + w/2 <= y <= d_max - w/2.

Solved by a fixed number of scaled-ADMM iterations: a least-squares step on xi whose matrix
[Q + sum rho_b F_b^T F_b, A^T; A, 0] does not depend on the scene (absent obstacles are
masked, not moved), so it is inverted once when the layer is built; then projections of
F xi + w onto the sets, and a dual step. Unrolled, backpropagation is matrix products only.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from lego_drive.planner.basis import bernstein

V0_SQ = 1.0  # (m/s)^2: the speed floor of the curvature bound


@dataclass(frozen=True)
class OptimizerConfig:
    """Defaults from a sweep on the seeded scene set (see docs/planner.md)."""

    order: int = 10
    horizon_s: float = 6.0
    n_samples: int = 100
    iterations: int = 150
    rho_obstacle: float = 20.0
    rho_velocity: float = 20.0
    rho_accel: float = 20.0
    rho_lane: float = 20.0
    jerk_weight: float = 1.0
    partial_indices: tuple[int, ...] = ()  # coefficients of xi = (c_x, c_y) fixed by A~ xi = xi~
    ego_length_m: float = 4.6
    ego_width_m: float = 1.9
    obstacle_margin_m: float = 0.3


@dataclass
class PlanningProblem:
    """A batch of problems; every tensor has a leading batch dimension B. Frenet frame, SI units.

    init: (B, 6) x0, y0, vx0, vy0, ax0, ay0; term: (B, 6) the same at t = T;
    obstacles: (B, K, 6) x, y, vx, vy, length, width; obstacle_mask: (B, K) 1 where present;
    lane: (B, 2) d_min, d_max; limits: (B, 3) v_max, a_max, kappa_max.
    """

    init: torch.Tensor
    term: torch.Tensor
    obstacles: torch.Tensor
    obstacle_mask: torch.Tensor
    lane: torch.Tensor
    limits: torch.Tensor

    @property
    def batch(self) -> int:
        return self.init.shape[0]

    def to(self, dtype=None, device=None) -> "PlanningProblem":
        f = lambda x: x.to(dtype=dtype, device=device)  # noqa: E731
        return PlanningProblem(*(f(getattr(self, k)) for k in
                                 ("init", "term", "obstacles", "obstacle_mask", "lane", "limits")))


@dataclass
class Solution:
    coeffs: torch.Tensor  # (B, 2, n+1)
    t: torch.Tensor  # (N,)
    x: torch.Tensor  # (B, N) along the lane
    y: torch.Tensor  # (B, N) lateral
    heading: torch.Tensor
    speed: torch.Tensor
    accel: torch.Tensor
    curvature: torch.Tensor
    residuals: dict[str, torch.Tensor] = field(default_factory=dict)  # (B,) max violation per constraint
    cost: torch.Tensor | None = None  # (B,) sum of squared jerk

    @property
    def max_violation(self) -> torch.Tensor:
        return torch.stack([v for k, v in self.residuals.items()], dim=1).amax(dim=1)


class TrajectoryOptimizer(torch.nn.Module):
    def __init__(self, config: OptimizerConfig = OptimizerConfig(), dtype=torch.float64, device="cpu"):
        super().__init__()
        self.cfg = config
        t, P, Pd, Pdd, Pddd = bernstein(config.order, config.horizon_s, config.n_samples)
        n = config.order + 1
        c = config
        Q = c.jerk_weight * Pddd.T @ Pddd
        self._K_obs = 5
        base = Q + c.rho_velocity * Pd.T @ Pd + c.rho_accel * Pdd.T @ Pdd
        # the obstacle block's weight is the same for every problem: masked obstacles project onto
        # themselves and cost nothing, so the matrix stays scene-independent
        Mx = base + c.rho_obstacle * self._K_obs * P.T @ P
        My = Mx + c.rho_lane * P.T @ P
        A = np.vstack([P[0], Pd[0], Pdd[0], P[-1], Pd[-1], Pdd[-1]])  # 6 boundary rows per axis
        self.partial = [tuple(i for i in c.partial_indices if i < n), tuple(i - n for i in c.partial_indices if i >= n)]
        kkt_inv, kkt0_inv = [], []
        for M, part in ((Mx, self.partial[0]), (My, self.partial[1])):
            Aa = np.vstack([A] + [np.eye(n)[list(part)]] if part else [A])
            m = Aa.shape[0]
            K = np.block([[M, Aa.T], [Aa, np.zeros((m, m))]])
            kkt_inv.append(np.linalg.inv(K))
            # the start: minimum jerk under the equalities alone (the boundary rows remove jerk's null space)
            K0 = np.block([[Q, Aa.T], [Aa, np.zeros((m, m))]])
            kkt0_inv.append(np.linalg.inv(K0))
        sizes = {len(self.partial[0]), len(self.partial[1])}
        if len(sizes) != 1:
            raise ValueError("partial_indices must fix as many x as y coefficients")
        self.m_eq = 6 + len(self.partial[0])
        as_t = lambda a: torch.as_tensor(a, dtype=dtype, device=device)  # noqa: E731
        self.register_buffer("t", as_t(t))
        self.register_buffer("P", as_t(P))
        self.register_buffer("Pd", as_t(Pd))
        self.register_buffer("Pdd", as_t(Pdd))
        self.register_buffer("Pddd", as_t(Pddd))
        self.register_buffer("basis", as_t(np.vstack([P, Pd, Pdd])))  # (3N, n)
        self.register_buffer("kkt_inv", as_t(np.stack(kkt_inv)))  # (2, n+m, n+m)
        self.register_buffer("kkt0_inv", as_t(np.stack(kkt0_inv)))
        self.n = n

    @property
    def max_obstacles(self) -> int:
        return self._K_obs

    def _boundary_rhs(self, prob: PlanningProblem, partial: torch.Tensor | None) -> torch.Tensor:
        i, f = prob.init, prob.term
        bx = torch.stack([i[:, 0], i[:, 2], i[:, 4], f[:, 0], f[:, 2], f[:, 4]], dim=1)
        by = torch.stack([i[:, 1], i[:, 3], i[:, 5], f[:, 1], f[:, 3], f[:, 5]], dim=1)
        b = torch.stack([bx, by], dim=1)  # (B, 2, 6)
        if self.m_eq > 6:
            if partial is None:
                raise ValueError("this optimizer fixes coefficients: pass partial=(B, len(partial_indices))")
            k = len(self.partial[0])
            b = torch.cat([b, torch.stack([partial[:, :k], partial[:, k:]], dim=1)], dim=2)
        return b

    def _solve_xi(self, lin: torch.Tensor, b: torch.Tensor, inv: torch.Tensor | None = None) -> torch.Tensor:
        """xi from a fixed KKT inverse: lin (B, 2, n) linear term, b (B, 2, m) equality right side."""
        rhs = torch.cat([lin, b], dim=2)  # (B, 2, n+m)
        sol = torch.einsum("aij,baj->bai", self.kkt_inv if inv is None else inv, rhs)
        return sol[..., : self.n]

    def forward(self, prob: PlanningProblem, iterations: int | None = None, partial: torch.Tensor | None = None,
                init_duals: torch.Tensor | None = None, init_xi: torch.Tensor | None = None,
                return_history: bool = False) -> Solution:
        """Solve a batch. `init_xi` (B, 2, n) replaces the minimum-jerk start (a learned warm start)."""
        c = self.cfg
        K = self._K_obs
        B = prob.batch
        if prob.obstacles.shape[1] != K:
            raise ValueError(f"the optimizer plans against exactly {K} obstacle slots; pad with obstacle_mask=0")
        N = c.n_samples
        iters = c.iterations if iterations is None else iterations
        b = self._boundary_rhs(prob, partial)
        t = self.t
        ob = prob.obstacles
        mask = prob.obstacle_mask.to(t.dtype)  # (B, K)
        ox = ob[:, :, 0:1] + ob[:, :, 2:3] * t  # (B, K, N)
        oy = ob[:, :, 1:2] + ob[:, :, 3:4] * t
        a_ax = (ob[:, :, 4:5] + c.ego_length_m) / 2 + c.obstacle_margin_m  # semi-axes (B, K, 1)
        b_ax = (ob[:, :, 5:6] + c.ego_width_m) / 2 + c.obstacle_margin_m
        v_max, a_max, k_max = prob.limits[:, 0:1], prob.limits[:, 1:2], prob.limits[:, 2:3]
        y_lo = prob.lane[:, 0:1] + c.ego_width_m / 2
        y_hi = prob.lane[:, 1:2] - c.ego_width_m / 2
        rho_o, rho_v, rho_a, rho_l = c.rho_obstacle, c.rho_velocity, c.rho_accel, c.rho_lane

        if init_xi is None:
            xi = self._solve_xi(torch.zeros(B, 2, self.n, dtype=t.dtype, device=t.device), b, self.kkt0_inv)
        else:
            xi = init_xi
        # scaled duals, one per constraint row: obstacles (B,K,2,N), velocity/accel (B,2,N), lane (B,N)
        if init_duals is not None:
            w_o, w_v, w_a, w_l = self.unpack_duals(init_duals)
        else:
            w_o = torch.zeros(B, K, 2, N, dtype=t.dtype, device=t.device)
            w_v = torch.zeros(B, 2, N, dtype=t.dtype, device=t.device)
            w_a = torch.zeros(B, 2, N, dtype=t.dtype, device=t.device)
            w_l = torch.zeros(B, N, dtype=t.dtype, device=t.device)
        history = []
        for _ in range(iters):
            q = xi @ self.basis.T  # (B, 2, 3N): positions, velocities, accelerations
            pos, vel, acc = q[..., :N], q[..., N:2 * N], q[..., 2 * N:]
            # projections of F xi + w onto the constraint sets
            zx = pos[:, None, 0] + w_o[:, :, 0] - ox
            zy = pos[:, None, 1] + w_o[:, :, 1] - oy
            # radial projection in ellipse-normalised coordinates: the polar form's closed solution
            # (alpha = atan2(a zy, b zx), d = max(1, r)) without any trigonometry
            r = torch.sqrt((zx / a_ax) ** 2 + (zy / b_ax) ** 2 + 1e-12)
            grow = torch.where(mask[..., None] > 0, torch.clamp(1.0 / r, min=1.0), torch.ones_like(r))
            ex, ey = ox + zx * grow, oy + zy * grow
            zv = vel + w_v
            zv = torch.stack([torch.clamp(zv[:, 0], min=0.0), zv[:, 1]], dim=1)  # forward only
            speed = torch.sqrt(zv[:, 0] ** 2 + zv[:, 1] ** 2 + 1e-12)
            cos_v, sin_v = zv[:, 0] / speed, zv[:, 1] / speed
            d_v = torch.minimum(speed, v_max)
            e_v = torch.stack([d_v * cos_v, d_v * sin_v], dim=1)
            za = acc + w_a
            a_lon = za[:, 0] * cos_v + za[:, 1] * sin_v
            a_lat = -za[:, 0] * sin_v + za[:, 1] * cos_v
            lat_cap = torch.minimum(k_max * (d_v**2 + V0_SQ), a_max)
            a_lat = torch.maximum(torch.minimum(a_lat, lat_cap), -lat_cap)
            a_lon = torch.maximum(torch.minimum(a_lon, a_max), -a_max)
            mag = torch.sqrt(a_lon**2 + a_lat**2 + 1e-12)
            shrink = torch.clamp(a_max / mag, max=1.0)
            a_lon, a_lat = a_lon * shrink, a_lat * shrink
            e_a = torch.stack([a_lon * cos_v - a_lat * sin_v, a_lon * sin_v + a_lat * cos_v], dim=1)
            zl = pos[:, 1] + w_l
            e_l = torch.maximum(torch.minimum(zl, y_hi), y_lo)
            # dual steps
            w_o = zx + ox - ex, zy + oy - ey
            w_o = torch.stack(w_o, dim=2)
            w_v = vel + w_v - e_v
            w_a = za - e_a
            w_l = zl - e_l
            # the least-squares step on xi
            t_o = torch.stack([ex, ey], dim=2) - w_o  # (B, K, 2, N)
            lin_pos = rho_o * t_o.sum(dim=1)
            lin_pos = lin_pos + torch.stack([torch.zeros_like(e_l), rho_l * (e_l - w_l)], dim=1)
            lin = torch.cat([lin_pos, rho_v * (e_v - w_v), rho_a * (e_a - w_a)], dim=2) @ self.basis
            xi = self._solve_xi(lin, b)
            if return_history:
                history.append(xi)
        sol = self.evaluate(xi, prob)
        if return_history:
            sol.residuals["history"] = torch.stack(history, dim=1)
        sol.residuals.pop("history", None) if not return_history else None
        self.last_duals = self.pack_duals(w_o, w_v, w_a, w_l)
        return sol

    def pack_duals(self, w_o, w_v, w_a, w_l) -> torch.Tensor:
        B = w_v.shape[0]
        return torch.cat([w_o.reshape(B, -1), w_v.reshape(B, -1), w_a.reshape(B, -1), w_l.reshape(B, -1)], dim=1)

    def unpack_duals(self, w: torch.Tensor):
        B, N, K = w.shape[0], self.cfg.n_samples, self._K_obs
        i = 0
        parts = []
        for shape in ((K, 2, N), (2, N), (2, N), (N,)):
            size = int(np.prod(shape))
            parts.append(w[:, i:i + size].reshape(B, *shape))
            i += size
        return parts

    @property
    def dual_size(self) -> int:
        N, K = self.cfg.n_samples, self._K_obs
        return K * 2 * N + 2 * N + 2 * N + N

    def violation_norm(self, xi: torch.Tensor, prob: PlanningProblem) -> torch.Tensor:
        """(B,) ||max(0, g)||_2 over every constraint sample: L_planner of the paper."""
        c = self.cfg
        pos, vel, acc = xi @ self.P.T, xi @ self.Pd.T, xi @ self.Pdd.T
        ob, t = prob.obstacles, self.t
        wx = pos[:, None, 0] - (ob[:, :, 0:1] + ob[:, :, 2:3] * t)
        wy = pos[:, None, 1] - (ob[:, :, 1:2] + ob[:, :, 3:4] * t)
        a_ax = (ob[:, :, 4:5] + c.ego_length_m) / 2 + c.obstacle_margin_m
        b_ax = (ob[:, :, 5:6] + c.ego_width_m) / 2 + c.obstacle_margin_m
        r = torch.sqrt((wx / a_ax) ** 2 + (wy / b_ax) ** 2 + 1e-9)
        pen = torch.clamp(1.0 - r, min=0.0) * torch.minimum(a_ax, b_ax) * prob.obstacle_mask[..., None]
        speed = torch.sqrt(vel[:, 0] ** 2 + vel[:, 1] ** 2 + 1e-9)
        v_max, a_max, k_max = prob.limits[:, 0:1], prob.limits[:, 1:2], prob.limits[:, 2:3]
        amag = torch.sqrt(acc[:, 0] ** 2 + acc[:, 1] ** 2 + 1e-9)
        a_lat = (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / torch.clamp(speed, min=1e-3)
        lo = prob.lane[:, 0:1] + c.ego_width_m / 2
        hi = prob.lane[:, 1:2] - c.ego_width_m / 2
        parts = [pen.flatten(1), torch.clamp(pos[:, 1] - hi, min=0), torch.clamp(lo - pos[:, 1], min=0),
                 torch.clamp(speed - v_max, min=0), torch.clamp(-vel[:, 0], min=0), torch.clamp(amag - a_max, min=0),
                 torch.clamp(a_lat.abs() - torch.minimum(k_max * (speed**2 + V0_SQ), a_max), min=0)]
        return torch.sqrt((torch.cat(parts, dim=1) ** 2).sum(dim=1) + 1e-12)

    def evaluate(self, xi: torch.Tensor, prob: PlanningProblem) -> Solution:
        """Sampled trajectory, cost and true constraint violations of coefficients `xi`."""
        c = self.cfg
        pos = xi @ self.P.T
        vel = xi @ self.Pd.T
        acc = xi @ self.Pdd.T
        jerk = xi @ self.Pddd.T
        speed = torch.sqrt(vel[:, 0] ** 2 + vel[:, 1] ** 2 + 1e-12)
        cross = vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]
        curvature = cross / torch.clamp(speed, min=0.5) ** 3
        a_lat = cross / torch.clamp(speed, min=1e-3)
        ob = prob.obstacles
        t = self.t
        wx = pos[:, None, 0] - (ob[:, :, 0:1] + ob[:, :, 2:3] * t)
        wy = pos[:, None, 1] - (ob[:, :, 1:2] + ob[:, :, 3:4] * t)
        a_ax = (ob[:, :, 4:5] + c.ego_length_m) / 2 + c.obstacle_margin_m
        b_ax = (ob[:, :, 5:6] + c.ego_width_m) / 2 + c.obstacle_margin_m
        r = torch.sqrt((wx / a_ax) ** 2 + (wy / b_ax) ** 2 + 1e-12)
        pen = torch.clamp(1.0 - r, min=0.0) * torch.minimum(a_ax, b_ax) * prob.obstacle_mask[..., None]
        v_max, a_max, k_max = prob.limits[:, 0:1], prob.limits[:, 1:2], prob.limits[:, 2:3]
        amag = torch.sqrt(acc[:, 0] ** 2 + acc[:, 1] ** 2 + 1e-12)
        lane_lo = prob.lane[:, 0:1] + c.ego_width_m / 2
        lane_hi = prob.lane[:, 1:2] - c.ego_width_m / 2
        i, f = prob.init, prob.term
        bc = torch.stack([pos[:, 0, 0] - i[:, 0], pos[:, 1, 0] - i[:, 1], vel[:, 0, 0] - i[:, 2], vel[:, 1, 0] - i[:, 3],
                          acc[:, 0, 0] - i[:, 4], acc[:, 1, 0] - i[:, 5], pos[:, 0, -1] - f[:, 0],
                          pos[:, 1, -1] - f[:, 1], vel[:, 0, -1] - f[:, 2], vel[:, 1, -1] - f[:, 3]], dim=1)
        residuals = {
            "collision_m": pen.amax(dim=(1, 2)),
            "lane_m": torch.clamp(torch.maximum(pos[:, 1] - lane_hi, lane_lo - pos[:, 1]), min=0).amax(dim=1),
            "speed_mps": torch.maximum(torch.clamp(speed - v_max, min=0), torch.clamp(-vel[:, 0], min=0)).amax(dim=1),
            "accel_mps2": torch.clamp(amag - a_max, min=0).amax(dim=1),
            "lat_accel_mps2": torch.clamp(a_lat.abs() - torch.minimum(k_max * (speed**2 + V0_SQ), a_max),
                                          min=0).amax(dim=1),
            "boundary": bc.abs().amax(dim=1),
        }
        dt = float(self.cfg.horizon_s) / (self.cfg.n_samples - 1)
        cost = (jerk**2).sum(dim=(1, 2)) * dt
        return Solution(xi, t, pos[:, 0], pos[:, 1], torch.atan2(vel[:, 1], vel[:, 0]), speed,
                        torch.sqrt(acc[:, 0] ** 2 + acc[:, 1] ** 2), curvature, residuals, cost)
