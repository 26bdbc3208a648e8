"""Reference solvers on the same problem, for tests and benchmarks (dev dependencies):
OSQP on the convex part (jerk cost and boundary conditions, lane bounds), IPOPT via CasADi on
the full non-convex problem with the same constraints, sampled at the same times."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lego_drive.planner.basis import bernstein
from lego_drive.planner.optimizer import V0_SQ, OptimizerConfig


@dataclass
class RefResult:
    xi: np.ndarray  # (2, n+1)
    ok: bool
    seconds: float
    iterations: int = 0


def _mats(cfg: OptimizerConfig):
    t, P, Pd, Pdd, Pddd = bernstein(cfg.order, cfg.horizon_s, cfg.n_samples)
    A = np.vstack([P[0], Pd[0], Pdd[0], P[-1], Pd[-1], Pdd[-1]])
    return t, P, Pd, Pdd, Pddd, A


def _b(init, term):
    bx = np.array([init[0], init[2], init[4], term[0], term[2], term[4]])
    by = np.array([init[1], init[3], init[5], term[1], term[3], term[5]])
    return bx, by


def osqp_convex(cfg: OptimizerConfig, init, term, lane=None) -> RefResult:
    """min jerk s.t. boundary conditions (and lane bounds on y, if given): a QP."""
    import osqp
    import scipy.sparse as sp

    t, P, Pd, Pdd, Pddd, A = _mats(cfg)
    n = P.shape[1]
    dt = cfg.horizon_s / (cfg.n_samples - 1)
    Q = 2 * dt * cfg.jerk_weight * Pddd.T @ Pddd
    bx, by = _b(init, term)
    H = sp.block_diag([Q, Q], format="csc")
    Aeq = sp.block_diag([A, A])
    rows, lo, hi = [Aeq], [np.concatenate([bx, by])], [np.concatenate([bx, by])]
    if lane is not None:
        hw = cfg.ego_width_m / 2
        rows.append(sp.hstack([sp.csc_matrix((cfg.n_samples, n)), sp.csc_matrix(P)]))
        lo.append(np.full(cfg.n_samples, lane[0] + hw))
        hi.append(np.full(cfg.n_samples, lane[1] - hw))
    m = osqp.OSQP()
    m.setup(H, np.zeros(2 * n), sp.vstack(rows, format="csc"), np.concatenate(lo), np.concatenate(hi),
            verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True)
    t0 = time.perf_counter()
    r = m.solve(raise_error=False)
    return RefResult(r.x.reshape(2, n), r.info.status == "solved", time.perf_counter() - t0, r.info.iter)


class IpoptSolver:
    """The full problem in CasADi SX, built once; solved per scene with a warm start."""

    def __init__(self, cfg: OptimizerConfig, k_obs: int = 5, max_iter: int = 500, curvature: bool = True):
        import casadi as ca

        t, P, Pd, Pdd, Pddd, A = _mats(cfg)
        self.cfg, self.n = cfg, P.shape[1]
        n, N = self.n, cfg.n_samples
        xi = ca.SX.sym("xi", 2 * n)
        par = ca.SX.sym("p", 12 + k_obs * 7 + 2 + 3)  # init, term, obstacles(x,y,vx,vy,l,w,mask), lane, limits
        cx, cy = xi[:n], xi[n:]
        x, y = ca.mtimes(ca.DM(P), cx), ca.mtimes(ca.DM(P), cy)
        vx, vy = ca.mtimes(ca.DM(Pd), cx), ca.mtimes(ca.DM(Pd), cy)
        ax, ay = ca.mtimes(ca.DM(Pdd), cx), ca.mtimes(ca.DM(Pdd), cy)
        jx, jy = ca.mtimes(ca.DM(Pddd), cx), ca.mtimes(ca.DM(Pddd), cy)
        dt = cfg.horizon_s / (N - 1)
        cost = cfg.jerk_weight * dt * (ca.sumsqr(jx) + ca.sumsqr(jy))
        init, term = par[0:6], par[6:12]
        g, lbg, ubg = [], [], []
        Ad = ca.DM(A)
        g += [ca.mtimes(Ad, cx) - ca.vertcat(init[0], init[2], init[4], term[0], term[2], term[4]),
              ca.mtimes(Ad, cy) - ca.vertcat(init[1], init[3], init[5], term[1], term[3], term[5])]
        lbg += [0.0] * 12
        ubg += [0.0] * 12
        lane = par[12 + k_obs * 7: 14 + k_obs * 7]
        vmax, amax, kmax = par[14 + k_obs * 7], par[15 + k_obs * 7], par[16 + k_obs * 7]
        hw = cfg.ego_width_m / 2
        g += [y - (lane[0] + hw), (lane[1] - hw) - y]
        lbg += [0.0] * (2 * N)
        ubg += [ca.inf] * (2 * N)
        sp2 = vx**2 + vy**2
        g += [vmax**2 - sp2, amax**2 - (ax**2 + ay**2), vx]  # speed, acceleration, no reversing
        lbg += [0.0] * (3 * N)
        ubg += [ca.inf] * (3 * N)
        cross = vx * ay - vy * ax
        # |a_lat| = |cross| / v <= min(kappa (v^2 + V0^2), a_max), as in the torch layer, written
        # linearly in `cross` (squared forms with v^6 are badly scaled and stall IPOPT)
        if curvature:
            v = ca.sqrt(sp2 + 1e-4)
            g += [kmax * (sp2 + V0_SQ) * v - cross, kmax * (sp2 + V0_SQ) * v + cross, amax * v - cross,
                  amax * v + cross]
            lbg += [0.0] * (4 * N)
            ubg += [ca.inf] * (4 * N)
        tt = ca.DM(t)
        for k in range(k_obs):
            o = par[12 + 7 * k: 19 + 7 * k]
            a_ax = (o[4] + cfg.ego_length_m) / 2 + cfg.obstacle_margin_m
            b_ax = (o[5] + cfg.ego_width_m) / 2 + cfg.obstacle_margin_m
            ox, oy = o[0] + o[2] * tt, o[1] + o[3] * tt
            g += [o[6] * (((x - ox) / a_ax) ** 2 + ((y - oy) / b_ax) ** 2 - 1.0)]
            lbg += [0.0] * N
            ubg += [ca.inf] * N
        self.lbg, self.ubg = lbg, ubg
        nlp = {"x": xi, "p": par, "f": cost, "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("planner", "ipopt", nlp, {
            "ipopt.print_level": 0, "print_time": 0, "ipopt.max_iter": max_iter, "ipopt.tol": 1e-6,
            "ipopt.constr_viol_tol": 1e-4, "ipopt.warm_start_init_point": "yes"})
        self.k_obs = k_obs

    def solve(self, init, term, obstacles, mask, lane, limits, xi0: np.ndarray) -> RefResult:
        p = np.concatenate([init, term, np.column_stack([obstacles, mask]).ravel(), lane, limits])
        t0 = time.perf_counter()
        r = self.solver(x0=xi0.ravel(), p=p, lbg=self.lbg, ubg=self.ubg)
        dt = time.perf_counter() - t0
        stats = self.solver.stats()
        return RefResult(np.asarray(r["x"]).reshape(2, self.n), bool(stats["success"]), dt,
                         int(stats.get("iter_count", 0)))
