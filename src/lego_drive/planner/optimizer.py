"""A batched, differentiable trajectory optimizer in the Frenet frame of the ego lane.

Variables: Bernstein coefficients xi = (c_x, c_y) of x(t) = s (along the lane) and y(t) = d
(to the left), t in [0, T]. Cost: sum of squared jerk. Equalities: position, velocity and
acceleration at t=0 and at t=T (the terminal state p_term), optionally some coefficients
fixed to a partial solution (A~ xi = xi~, rows of the identity). Inequalities, each written
as "F_b xi = e_b with e_b in a set" so that they can be met by projection:

- collision with K obstacles, ellipses moving at constant velocity (polar form):
  x - x_o(t) = a d cos(alpha), y - y_o(t) = b d sin(alpha), d >= 1, projected onto by the
  nearest point of the ellipse's exterior (the polar form's closed-form radial projection is
  kept as an option: its fixed points are not stationary where a != b, see docs/planner.md);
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

import functools
import warnings
from dataclasses import dataclass, field, fields

import numpy as np
import torch

from lego_drive.planner.basis import bernstein
from lego_protocol.ego import EGO_BODY
from lego_protocol.messages import PLAN_HORIZON_S

V0_SQ = 1.0  # (m/s)^2: the speed floor of the curvature bound


@dataclass(frozen=True)
class OptimizerConfig:
    """Defaults from a sweep on the seeded scene set (see docs/planner.md)."""

    order: int = 10
    horizon_s: float = PLAN_HORIZON_S
    n_samples: int = 100
    iterations: int = 50
    rho_obstacle: float = 20.0
    rho_velocity: float = 20.0
    rho_accel: float = 20.0
    rho_lane: float = 20.0
    jerk_weight: float = 1.0
    partial_indices: tuple[int, ...] = ()  # coefficients of xi = (c_x, c_y) fixed by A~ xi = xi~
    ego_length_m: float = EGO_BODY.length_m
    ego_width_m: float = EGO_BODY.width_m
    obstacle_margin_m: float = 0.3
    collision_projection: str = "nearest"  # or "polar": Shrestha et al.'s radial projection
    projection_newton_steps: int = 3  # for "nearest": Newton steps on the ellipse's boundary

    def __post_init__(self):
        if self.collision_projection not in PROJECTIONS:
            raise ValueError(f"collision_projection must be one of {sorted(PROJECTIONS)}, "
                             f"not {self.collision_projection!r}")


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

    def tensors(self) -> tuple[torch.Tensor, ...]:
        """The fields in declaration order, as PlanningProblem(*...) and the reference solvers take them."""
        return tuple(getattr(self, f.name) for f in fields(self))

    def to(self, dtype=None, device=None) -> "PlanningProblem":
        return PlanningProblem(*(x.to(dtype=dtype, device=device) for x in self.tensors()))

    def take(self, idx) -> "PlanningProblem":
        """The problems at `idx` (an index, slice or mask over the batch), batch dimension kept."""
        idx = slice(idx, idx + 1) if isinstance(idx, int) else idx
        return PlanningProblem(*(x[idx] for x in self.tensors()))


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
    violation_trace: torch.Tensor | None = None  # (iterations + 1, B) max violation of each iterate

    @property
    def max_violation(self) -> torch.Tensor:
        return torch.stack([v for k, v in self.residuals.items()], dim=1).amax(dim=1)


def _norm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """sqrt(a^2 + b^2), kept differentiable at 0 (torch.linalg.vector_norm over a size-2 axis is slow)."""
    return torch.sqrt(torch.addcmul(a * a, b, b) + 1e-12)


def project_polar(z: torch.Tensor, ab: torch.Tensor, newton_steps: int = 0) -> torch.Tensor:
    """Points z (..., 2, N), relative to ellipse centres with semi-axes ab (..., 2, 1), moved onto
    the exterior along the ray from the centre: the polar form's closed solution
    (alpha = atan2(a zy, b zx), d = max(1, r)), without trigonometry."""
    zn = z * (1.0 / ab)  # not z / ab: the shipped NeuralPlanner was trained with these roundings
    return z / torch.clamp(_norm(zn[..., :1, :], zn[..., 1:, :]), max=1.0)


def project_nearest(z: torch.Tensor, ab: torch.Tensor, newton_steps: int = 3) -> torch.Tensor:
    """Points z (..., 2, N), relative to ellipse centres with semi-axes ab (..., 2, 1), moved to the
    nearest point of the ellipse's exterior (points outside stay).

    The nearest boundary point is (a^2 zx / (t + a^2), b^2 zy / (t + b^2)) with t the root in
    (-min(a^2, b^2), 0] of F(t) = (a zx / (t + a^2))^2 + (b zy / (t + b^2))^2 - 1, convex and
    decreasing there; Newton from the lower bound max(a |zx| - a^2, b |zy| - b^2), where F >= 0,
    rises to it monotonically. A final radial rescale puts the point on the boundary exactly.
    Gradients are the implicit function's at the root (`_NearestPoint`), so backpropagation keeps
    three tensors per call instead of every Newton step's."""
    if torch.is_grad_enabled() and (z.requires_grad or ab.requires_grad):
        return _NearestPoint.apply(z, ab, newton_steps)
    return _nearest_point(z, ab, newton_steps)[0]


def _nudge(z: torch.Tensor) -> torch.Tensor:
    """A point on an axis (the centre included) gets a side, 1 um away: the root is then defined."""
    return torch.where(z >= 0, torch.clamp(z, min=1e-6), torch.clamp(z, max=-1e-6))


def _nearest_point(z: torch.Tensor, ab: torch.Tensor, newton_steps: int):
    """(nearest exterior point, root t, inside mask) of project_nearest, without gradients."""
    a, b = ab[..., :1, :], ab[..., 1:, :]
    zx, zy = _nudge(z[..., :1, :]), _nudge(z[..., 1:, :])
    a2, b2 = a * a, b * b
    t = torch.maximum(a * zx.abs() - a2, b * zy.abs() - b2)
    for _ in range(newton_steps):
        ux, uy = a * zx / (t + a2), b * zy / (t + b2)
        f = torch.addcmul(ux * ux, uy, uy) - 1.0
        df = -2.0 * (ux * ux / (t + a2) + uy * uy / (t + b2))
        t = t - f / df
    p = torch.cat([a2 * zx / (t + a2), b2 * zy / (t + b2)], dim=-2)
    p = p / _norm(p[..., :1, :] / a, p[..., 1:, :] / b)
    zn = z / ab
    inside = torch.addcmul(zn[..., :1, :] ** 2, zn[..., 1:, :], zn[..., 1:, :]) < 1.0
    return torch.where(inside, p, z), t, inside


class _NearestPoint(torch.autograd.Function):
    """project_nearest with the implicit-function gradient: with alpha = t + a^2, beta = t + b^2,
    dp/dz = diag(a^2 / alpha, b^2 / beta) + (dp/dt) (dt/dz)^T, dt/dz = -(dF/dz) / (dF/dt), and
    likewise for the semi-axes; outside points pass the gradient through unchanged."""

    @staticmethod
    def forward(ctx, z, ab, newton_steps):
        p, t, inside = _nearest_point(z, ab, newton_steps)
        ctx.save_for_backward(z, ab, t, inside)
        return p

    @staticmethod
    def backward(ctx, g):
        z, ab, t, inside = ctx.saved_tensors
        a, b = ab[..., :1, :], ab[..., 1:, :]
        zx, zy = _nudge(z[..., :1, :]), _nudge(z[..., 1:, :])
        gx, gy = g[..., :1, :], g[..., 1:, :]
        a2, b2 = a * a, b * b
        al, be = t + a2, t + b2
        f_t = -2.0 * (a2 * zx * zx / al**3 + b2 * zy * zy / be**3)
        s = (-a2 * zx / al**2 * gx - b2 * zy / be**2 * gy) / f_t  # (dp/dt . g) / (dF/dt)
        gz_in = torch.cat([a2 / al * gx - 2.0 * a2 * zx / al**2 * s, b2 / be * gy - 2.0 * b2 * zy / be**2 * s], dim=-2)
        gz = torch.where(inside, gz_in, g)
        gab = None
        if ctx.needs_input_grad[1]:
            ga = 2.0 * a * zx * t / al**2 * gx - 2.0 * a * zx * zx * (t - a2) / al**3 * s
            gb = 2.0 * b * zy * t / be**2 * gy - 2.0 * b * zy * zy * (t - b2) / be**3 * s
            gab = torch.where(inside, torch.cat([ga, gb], dim=-2), torch.zeros_like(g)).sum_to_size(ab.shape)
        return gz, gab, None


PROJECTIONS = {"nearest": project_nearest, "polar": project_polar}


def admm_step(state: tuple, ctx: tuple, project=project_nearest, newton_steps: int = 3) -> tuple:
    """One scaled-ADMM iteration: projections of F xi + w onto the sets, dual steps, the fixed
    least-squares step. A pure function of tensors, so that it can be compiled and unrolled."""
    xi, w_o, w_v, w_a, w_l = state
    o, rho_o_sum, ab, v_max, a_max, k_max, y_lo, y_hi, basis, kkt_g, xi_b, rho = ctx
    N = o.shape[-1]
    q = xi @ basis.T  # (B, 2, 3N): positions, velocities, accelerations
    pos, vel, acc = q[..., :N], q[..., N:2 * N], q[..., 2 * N:]
    z = pos[:, None] - o + w_o
    e_o = project(z, ab, newton_steps)
    w_o = z - e_o
    # speed (forward only) and its direction, which the acceleration split needs
    zraw = vel + w_v
    zv = torch.cat([torch.clamp(zraw[:, :1], min=0.0), zraw[:, 1:]], dim=1)
    speed = _norm(zv[:, :1], zv[:, 1:])  # (B, 1, N)
    u = zv / speed  # unit tangent (cos, sin)
    d_v = torch.minimum(speed, v_max)
    e_v = u * d_v
    w_v = zraw - e_v
    # acceleration: (lon, lat) in the tangent frame, a box on lat (curvature), then the magnitude
    za = acc + w_a
    a_lon = torch.addcmul(za[:, :1] * u[:, :1], za[:, 1:], u[:, 1:])
    a_lat = za[:, 1:] * u[:, :1] - za[:, :1] * u[:, 1:]
    lat_cap = torch.minimum(k_max * (d_v * d_v + V0_SQ), a_max)
    a_lat = torch.maximum(torch.minimum(a_lat, lat_cap), -lat_cap)
    shrink = torch.clamp(a_max / _norm(a_lon, a_lat), max=1.0)
    a_lon, a_lat = a_lon * shrink, a_lat * shrink
    e_a = torch.cat([a_lon * u[:, :1] - a_lat * u[:, 1:], a_lon * u[:, 1:] + a_lat * u[:, :1]], dim=1)
    w_a = za - e_a
    # lane bounds on y
    zl = pos[:, 1] + w_l
    e_l = torch.maximum(torch.minimum(zl, y_hi), y_lo)
    w_l = zl - e_l
    # the least-squares step on xi against the targets e - w of every block
    t_pos = rho_o_sum + rho[0] * (e_o - w_o).sum(dim=1)
    t_pos = torch.cat([t_pos[:, :1], t_pos[:, 1:] + rho[3] * (e_l - w_l)[:, None]], dim=1)
    lin = torch.cat([t_pos, rho[1] * (e_v - w_v), rho[2] * (e_a - w_a)], dim=2) @ basis
    xi = torch.einsum("aij,baj->bai", kkt_g, lin) + xi_b
    return xi, w_o, w_v, w_a, w_l


def admm_steps(state: tuple, ctx: tuple, count: int, project=project_nearest, newton_steps: int = 3) -> tuple:
    """`count` iterations in a row: what gets compiled, so that one call covers several."""
    for _ in range(count):
        state = admm_step(state, ctx, project, newton_steps)
    return state


class _CompiledSteps:
    """`steps` (admm_steps with its projection bound) through torch.compile (one graph for every
    batch size), falling back to eager once if compilation fails."""

    def __init__(self, steps, block: int):
        self.block = block
        self.eager = steps
        self._fn = torch.compile(steps, dynamic=True)

    @property
    def compiled(self) -> bool:
        return self._fn is not self.eager

    def __call__(self, state, ctx, count: int):
        for _ in range(count // self.block):
            state = self._run(state, ctx, self.block)
        return self.eager(state, ctx, count % self.block)

    def _run(self, state, ctx, count):
        try:
            return self._fn(state, ctx, count)
        except Exception as exc:  # noqa: BLE001 - any backend failure: the eager step is the same maths
            if not self.compiled:
                raise
            warnings.warn(f"torch.compile failed ({type(exc).__name__}); the optimizer runs eagerly")
            self._fn = self.eager
            return self.eager(state, ctx, count)


class TrajectoryOptimizer(torch.nn.Module):
    def __init__(self, config: OptimizerConfig = OptimizerConfig(), dtype=torch.float64, device="cpu",
                 compile: bool = False, compile_block: int = 10):
        """`compile=True` fuses blocks of `compile_block` iterations with torch.compile (a one-off
        compilation per dtype, tens of seconds; then several times faster); where no compiler
        works it warns and runs eagerly."""
        super().__init__()
        self.cfg = config
        steps = functools.partial(admm_steps, project=PROJECTIONS[config.collision_projection],
                                  newton_steps=config.projection_newton_steps)
        self._steps = _CompiledSteps(steps, compile_block) if compile else steps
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
    def compiled(self) -> bool:
        """Whether the iterations run through torch.compile (False also after a fallback to eager)."""
        return isinstance(self._steps, _CompiledSteps) and self._steps.compiled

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

    def _solve_xi(self, lin: torch.Tensor, b: torch.Tensor, inv: torch.Tensor) -> torch.Tensor:
        """xi from a fixed KKT inverse: lin (B, 2, n) linear term, b (B, 2, m) equality right side."""
        rhs = torch.cat([lin, b], dim=2)  # (B, 2, n+m)
        sol = torch.einsum("aij,baj->bai", inv, rhs)
        return sol[..., : self.n]

    def forward(self, prob: PlanningProblem, iterations: int | None = None, partial: torch.Tensor | None = None,
                init_duals: torch.Tensor | None = None, init_xi: torch.Tensor | None = None,
                trace: bool = False) -> Solution:
        """Solve a batch. `init_xi` (B, 2, n) replaces the minimum-jerk start (a learned warm start);
        `trace=True` also records the max violation of every iterate (`Solution.violation_trace`)."""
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
        # obstacle centres o (B, K, 2, N) and semi-axes (B, K, 2, 1); absent obstacles get tiny axes,
        # so every point lies outside them and projects onto itself
        o = torch.stack([ob[:, :, 0:1] + ob[:, :, 2:3] * t, ob[:, :, 1:2] + ob[:, :, 3:4] * t], dim=2)
        a_ax = (ob[:, :, 4:5] + c.ego_length_m) / 2 + c.obstacle_margin_m
        b_ax = (ob[:, :, 5:6] + c.ego_width_m) / 2 + c.obstacle_margin_m
        ab = torch.stack([a_ax, b_ax], dim=2)
        ab = torch.where(prob.obstacle_mask[:, :, None, None] > 0, ab, torch.full_like(ab, 1e-9))
        lim = prob.limits[:, :, None]  # (B, 3, 1): v_max, a_max, kappa_max
        y_lo = prob.lane[:, 0:1] + c.ego_width_m / 2
        y_hi = prob.lane[:, 1:2] - c.ego_width_m / 2
        # xi = G lin + H b with the fixed KKT inverse; H b is the same at every iteration
        xi_b = torch.einsum("aij,baj->bai", self.kkt_inv[:, : self.n, self.n:], b)
        ctx = (o, c.rho_obstacle * o.sum(dim=1), ab, lim[:, 0:1], lim[:, 1:2], lim[:, 2:3], y_lo, y_hi,
               self.basis, self.kkt_inv[:, : self.n, : self.n], xi_b,
               torch.tensor([c.rho_obstacle, c.rho_velocity, c.rho_accel, c.rho_lane], dtype=t.dtype, device=t.device))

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
        state = (xi, w_o, w_v, w_a, w_l)
        if trace:
            history = [self.evaluate(xi, prob).max_violation]
            for _ in range(iters):
                state = self._steps(state, ctx, 1)
                history.append(self.evaluate(state[0], prob).max_violation)
        else:
            state = self._steps(state, ctx, iters)
        xi, w_o, w_v, w_a, w_l = state
        sol = self.evaluate(xi, prob)
        if trace:
            sol.violation_trace = torch.stack(history)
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
