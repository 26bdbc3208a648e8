"""The planner agent: goal hint -> terminal state -> differentiable optimizer -> Plan.

The terminal state p_term (where the ego should be, and how fast, 6 s from now) comes from the
oracle's longitudinal reasoning — the stop at the goal, the gap to the vehicle ahead, red
lights, yielding — the role LeGo-Drive gives its NeuralPlanner. The trajectory itself is the
optimizer's: minimum jerk under speed, acceleration, curvature, lane and collision
constraints with the 5 nearest obstacles, in the Frenet frame of the ego lane.

`plan(snapshot, target, kind)` picks one of four ways, and the Plan says which (`Plan.method`):
"braking" (a stop within braking distance at walking pace: the oracle's own profile),
"two_piece" (a lane change due 2-4.5 s ahead, or a pass goal there that the trajectory would
cross more than `pass_miss_m` to its side: the plain optimizer over that shorter horizon, then
the goal's lane), and otherwise "neural" (the NeuralPlanner given, as the learned agent
gives its own) or "optimizer" (the plain optimizer); "yield" where that trajectory would come
nearer a person than the rules allow, and the rules' own plan is driven instead.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import torch

from lego_protocol import geometry as geo
from lego_protocol.messages import GoalHint, Observation, Plan
from lego_protocol.snapshot import Snapshot
from lego_drive.agents.oracle import OracleAgent, OracleConfig, path_at
from lego_drive.frenet import FrenetFrame
from lego_drive.planner import OptimizerConfig, PlanningProblem, TrajectoryOptimizer

from lego_drive.model import A_MAX_MPS2, KAPPA_MAX, LANE_MARGIN_M, V_MAX_MPS


@dataclass(frozen=True)
class PlannerAgentConfig:
    """The planner agent's thresholds (tuned on the dev backbone sets, docs/agent.md)."""

    # the optimizer's limits: speed (raised to the current speed + 1 m/s when above), acceleration,
    # curvature (1/m) — the NeuralPlanner was trained with the same (lego_drive.model)
    v_max_mps: float = V_MAX_MPS
    a_max_mps2: float = A_MAX_MPS2
    kappa_max: float = KAPPA_MAX
    # a stop nearer than the car brakes for at comfort_decel_mps2, or within settle_m at walking pace
    # (a red light, a queue, a yield, a stop goal): the oracle's braking profile is the plan. The
    # optimizer's minimum-jerk plan over its 6 s horizon does not represent it: from walking pace it
    # does not reach rest within a replan (replanned every 0.5 s the car crept over a red stop line at
    # 0.3-0.7 m/s for 12 s while traffic behind changed lanes into it); a yield 7 m ahead at 6.7 m/s,
    # mid lane change, swung the car's heading 40 degrees into the oncoming lanes
    settle_mps: float = 2.0
    settle_m: float = 4.0
    comfort_decel_mps2: float = 2.0
    lane_margin_m: float = LANE_MARGIN_M  # kept between the car's side and the road's bounds
    # a lane change whose goal is this far to the side and this many seconds into the plan is
    # optimized over that shorter horizon to end at its goal (the 6 s minimum-jerk move passed such
    # goals 2.2-2.5 m short); horizons are rounded to this step, so each optimizer is built once
    lane_change_lateral_m: tuple[float, float] = (1.5, 4.5)
    lane_change_due_s: tuple[float, float] = (2.0, 4.5)
    horizon_step_s: float = 0.5
    # a pass goal (a turn's, straight on, a lane's) that the trajectory would cross farther than this
    # to its side, 2-4.5 s ahead and within a lane change's reach (lane_change_lateral_m's upper end),
    # is planned to in two pieces as well: leaving a turn with its heading still 50 degrees off the
    # road, the car swung out and back over 6 s and crossed its goal a lane over (six turns on dev,
    # downtown's three-lane roads most); 0 keeps one piece
    pass_miss_m: float = 1.0
    # a trajectory that comes nearer a person than the oracle's rules allow is not driven: the rules'
    # plan is (Plan.method "yield"); False drives the optimizer's as it is
    check_people: bool = True
    # ... and where both come too near, the one that drives less far over this long is (a replan and
    # its latency: what the car does before another plan can take over)
    people_compare_s: float = 1.0
    # a person walking ahead in the path nearer than the rules' following gap (min_gap_m + headway_s x
    # speed): a trajectory driving farther than the rules' plan over people_compare_s is not driven, theirs is
    follow_people_by_rules: bool = True


class PlannerAgent:
    name = "planner"
    track = "privileged"  # lego_protocol.tracks: the oracle's rules and the optimizer read lanes, lights, obstacles
    reads_goal_hint = True

    def __init__(self, iterations: int = 100, wants_frames: bool = False, oracle: OracleConfig | None = None,
                 planner=None, config: PlannerAgentConfig | None = None):
        """`planner(problem) -> Solution` replaces the plain optimizer (the learned agent passes its
        NeuralPlanner); it must plan for at most `max_obstacles` obstacles like the optimizer."""
        self.cfg = config or PlannerAgentConfig()
        self.oracle = OracleAgent(oracle)
        self.opt = TrajectoryOptimizer(OptimizerConfig(iterations=iterations))
        self.iterations = iterations
        self._short: dict[float, TrajectoryOptimizer] = {}  # optimizers of shorter horizons, by seconds
        self.planner = planner
        self.wants_frames = wants_frames
        self.last_violation = 0.0

    def _lane_change_due(self, g: GoalHint, kind: str, fr: FrenetFrame, ref: Plan, s0: float, d0: float,
                         sf: float) -> tuple[float, float, float, float] | None:
        """(seconds, s, d, speed) at the goal of a lane change that this plan reaches well before
        its horizon, else None. The optimizer's lateral move is minimum-jerk over its whole
        horizon: at cruise speed a change due 35 m ahead is half done when the car passes its goal."""
        if g.mode != "pass" or kind.split(":")[0] not in ("lane_left", "lane_right"):
            return None
        (sg,), (dg,) = fr.to_frenet([(g.x_m, g.y_m)])
        lat_lo, lat_hi = self.cfg.lane_change_lateral_m
        if not (lat_lo <= abs(dg - d0) <= lat_hi) or not (s0 < sg < sf):
            return None
        sr, _ = fr.to_frenet(np.column_stack([ref.x_m, ref.y_m]))
        return self._due(float(sg), float(dg), sr, ref.t_s, ref.speed_mps)

    def _due(self, sg: float, dg: float, s, t, speed) -> tuple[float, float, float, float] | None:
        """(seconds, s, d, speed) where the trajectory (`s` along the frame at times `t`) reaches the
        goal at (`sg`, `dg`), its time rounded to `horizon_step_s` (each horizon's optimizer is built
        once), if that is within `lane_change_due_s`; else None."""
        step = self.cfg.horizon_step_s
        t_g = round(float(np.interp(sg, np.maximum.accumulate(s), t)) / step) * step
        t_lo, t_hi = self.cfg.lane_change_due_s
        if t_g < t_lo or t_g > t_hi:
            return None
        return t_g, sg, dg, float(np.interp(t_g, t, speed))

    def _pass_missed(self, g: GoalHint, fr: FrenetFrame, t, s, d, speed,
                     d0: float) -> tuple[float, float, float, float] | None:
        """(seconds, s, d, speed) at a pass goal that this trajectory crosses more than
        `pass_miss_m` to its side, but no farther from it or from the car's lateral place than a lane
        change reaches (`lane_change_lateral_m`), within `lane_change_due_s`; else None. The
        optimizer's lateral move is minimum-jerk to its 6 s terminal state: a car leaving a turn with
        its heading still 50 degrees off the road it is on swings out and back over 6 s, and crossed
        its goal a lane over. A goal farther to the side is no lane's: a goal network's point 18 m to
        the side on test, driven to, took the car off the road."""
        if g.mode != "pass" or self.cfg.pass_miss_m <= 0:
            return None
        (sg,), (dg,) = fr.to_frenet([(g.x_m, g.y_m)])
        ahead = np.maximum.accumulate(s)
        if not (g.x_m > 0.0 and ahead[0] < sg < ahead[-1]):
            return None
        d_at = float(np.interp(sg, ahead, d))
        reach = self.cfg.lane_change_lateral_m[1]
        if not (self.cfg.pass_miss_m < abs(d_at - dg) <= reach and abs(dg - d0) <= reach):
            return None
        crossing, _ = fr.to_cartesian(np.array([sg]), np.array([d_at]))
        if float(np.hypot(*(crossing[0] - (g.x_m, g.y_m)))) > reach:  # the frame folds back (a turn's lane)
            return None
        return self._due(float(sg), float(dg), ahead, t, speed)

    def _solve(self, opt, init, term, obst, mask, lane, v0: float):
        """(t, s, d, speed) of `opt`'s trajectory from `init` to `term` (Frenet), one problem."""
        T = lambda a: torch.as_tensor(np.asarray(a, float)[None], dtype=torch.float64)  # noqa: E731
        prob = PlanningProblem(T(init), T(term), T(obst), T(mask), T(lane),
                               T([max(self.cfg.v_max_mps, v0 + 1.0), self.cfg.a_max_mps2, self.cfg.kappa_max]))
        with torch.no_grad():
            sol = opt(prob)
        self.last_violation = float(sol.max_violation[0])
        return (sol.t.double().numpy(), sol.x[0].double().numpy(), sol.y[0].double().numpy(),
                np.maximum(sol.speed[0].double().numpy(), 0.0))

    def _two_piece(self, g: GoalHint, fr, init, obst, mask, lane, v0, due) -> Plan:
        """The move to a pass goal (a lane change, or a goal `_pass_missed`) optimized to end at
        it, then the goal's lane followed to 6 s."""
        t_g, sg, dg, vg = due
        opt = self._short.get(t_g)
        if opt is None:
            opt = self._short[t_g] = TrajectoryOptimizer(OptimizerConfig(iterations=self.iterations, horizon_s=t_g))
        t1, s1, d1, v1 = self._solve(opt, init, [sg, dg, vg, 0.0, 0.0, 0.0], obst, mask, lane, v0)
        horizon = self.opt.cfg.horizon_s
        t2 = np.linspace(t_g, horizon, int(round((horizon - t_g) / 0.1)) + 1)[1:]
        s2 = s1[-1] + vg * (t2 - t_g)
        t = np.concatenate([t1, t2])
        xy, _ = fr.to_cartesian(np.concatenate([s1, s2]), np.concatenate([d1, np.full_like(s2, dg)]))
        speed = np.concatenate([v1, np.full_like(t2, vg)])
        return Plan("", 0, t, xy[:, 0].copy(), xy[:, 1].copy(), speed, float(g.x_m), float(g.y_m), False,
                    agent=self.name, method="two_piece")

    def __call__(self, obs: Observation) -> Plan:
        if obs.goal_hint is None:
            raise ValueError("the planner agent needs a goal hint in the observation (or a goal network)")
        plan = self.plan(obs.snapshot, obs.goal_hint, obs.atomic_command)
        return replace(plan, run_id=obs.run_id, step=obs.step)

    def plan(self, snap: Snapshot, target: GoalHint, kind: str = "") -> Plan:
        """A plan from `snap` to `target` (ego frame: the goal hint, or a goal network's goal) for a
        step of `kind` (`lane_left`, ...: lane changes are planned differently; "" if unknown). Its
        run id and step are the caller's to fill in."""
        ref = self.oracle.plan(snap, target)  # the terminal state comes from here
        v0 = snap.ego.speed_mps
        cfg = self.cfg
        brake_m = max(cfg.settle_m if v0 <= cfg.settle_mps else 0.0, v0 ** 2 / (2 * cfg.comfort_decel_mps2))
        if ref.stops and float(np.hypot(np.diff(ref.x_m), np.diff(ref.y_m)).sum()) <= brake_m:
            self.last_violation = 0.0
            return replace(ref, agent=self.name, method="braking")
        line = snap.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        # initial state: the rear axle at the ego-frame origin, heading +x
        (s0,), (d0,) = fr.to_frenet([(0.0, 0.0)])
        h0 = float(fr.heading([s0])[0])
        rel = -h0  # ego yaw is 0 in its own frame
        init = [s0, d0, v0 * math.cos(rel), v0 * math.sin(rel), snap.ego.accel_mps2 * math.cos(rel), 0.0]
        (sf,), (df,) = fr.to_frenet([(ref.x_m[-1], ref.y_m[-1])])
        vf = float(ref.speed_mps[-1])
        term = [sf, df, vf, 0.0, 0.0, 0.0]
        obst = np.zeros((self.opt.max_obstacles, 6))
        mask = np.zeros(self.opt.max_obstacles)
        for k, ob in enumerate(snap.obstacles[: self.opt.max_obstacles]):
            (so,), (do,) = fr.to_frenet([(ob.x_m, ob.y_m)])
            ho = float(fr.heading([so])[0])
            vs = ob.vx_mps * math.cos(ho) + ob.vy_mps * math.sin(ho)
            vd = -ob.vx_mps * math.sin(ho) + ob.vy_mps * math.cos(ho)
            obst[k] = [so, do, vs, vd, ob.length_m, ob.width_m]
            mask[k] = 1.0
        half_w = snap.ego.width_m / 2 + cfg.lane_margin_m
        lane = [min(snap.road_right_m, d0 - half_w, df - half_w), max(snap.road_left_m, d0 + half_w, df + half_w)]
        early = self._lane_change_due(target, kind, fr, ref, s0, d0, sf)
        if early is not None:
            return self._clear_of_people(snap, self._two_piece(target, fr, init, obst, mask, lane, v0, early), ref)
        t, s, d, speed = self._solve(self.planner or self.opt, init, term, obst, mask, lane, v0)
        due = self._pass_missed(target, fr, t, s, d, speed, d0)
        if due is not None:
            return self._clear_of_people(snap, self._two_piece(target, fr, init, obst, mask, lane, v0, due), ref)
        xy, _ = fr.to_cartesian(s, d)
        plan = Plan("", 0, t, xy[:, 0].copy(), xy[:, 1].copy(), speed, float(target.x_m), float(target.y_m),
                    bool(ref.stops), agent=self.name, method="neural" if self.planner is not None else "optimizer")
        return self._clear_of_people(snap, plan, ref)

    def _clear_of_people(self, snap: Snapshot, plan: Plan, ref: Plan) -> Plan:
        """`plan`, or the rules' own where `plan` comes nearer a person than they allow (`yield`): the
        optimizer's terms keep the five nearest obstacles out of the car's box, not the rules' margin
        that widens with speed, and the NeuralPlanner's five iterations do not always keep even that
        (swerving towards a bay across a person walking along the kerb, on test). Where the rules'
        plan comes too near someone as well (a crowd on the kerb, where they pass people at a walking
        pace), the one that drives less far before the next plan can take over is kept. Behind someone
        walking ahead nearer than the rules' following gap, the rules' plan is driven where it drives less far."""
        if not self.cfg.check_people:
            return plan
        within = self.cfg.people_compare_s
        if self.oracle.person_conflict(snap, plan) is None:
            # following someone nearer than the rules' gap, the rules' pace: the optimizer's speed, smooth
            # from the car's own at every replan, closed on a walker in the lane to 1 m, who then stopped
            if self.cfg.follow_people_by_rules and _driven_m(plan, within) > _driven_m(ref, within) and \
                    self.oracle.person_followed_near(snap, plan):
                return replace(ref, agent=self.name, method="yield")
            return plan
        if self.oracle.person_conflict(snap, ref) is not None and _driven_m(plan, within) <= _driven_m(ref, within):
            return plan
        return replace(ref, agent=self.name, method="yield")


def _driven_m(plan: Plan, within_s: float) -> float:
    """How far `plan` drives (m of path) over its first `within_s` seconds."""
    t = np.linspace(0.0, min(within_s, float(plan.t_s[-1])), 11)
    return float(geo.cumulative_length(path_at(plan, t))[-1])
