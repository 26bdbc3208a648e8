"""An agent driven by lego_drive's differentiable planner: the goal hint, the ego lane and the
obstacles in, the optimizer's 6 s trajectory out (the privileged track).

lego-drive run --town grid --command "Stop at the bus stop" --agent examples.planner_agent:make
"""
import numpy as np
import torch

from lego_drive.frenet import FrenetFrame
from lego_drive.planner import OptimizerConfig, PlanningProblem, TrajectoryOptimizer
from lego_protocol import Observation, Plan


class PlannerDriven:
    track, reads_goal_hint, wants_frames, name = "privileged", True, False, "planner-example"

    def __init__(self, cruise_mps: float = 8.0, iterations: int = 50):
        self.cruise, self.opt = cruise_mps, TrajectoryOptimizer(OptimizerConfig(iterations=iterations))

    def __call__(self, obs: Observation) -> Plan:
        snap, goal, horizon = obs.snapshot, obs.goal_hint, self.opt.cfg.horizon_s
        fr = FrenetFrame(snap.ego_lane.centre, float(snap.ego_lane.s_m[0]))
        (s0,), (d0,) = fr.to_frenet([(0.0, 0.0)])  # the rear axle, where the plan starts
        back = snap.ego.centre_offset_m * np.array([np.cos(goal.heading_rad), np.sin(goal.heading_rad)])
        (sg,), (dg,) = fr.to_frenet([np.array([goal.x_m, goal.y_m]) - back])  # where the rear axle ends
        v0, reach = snap.ego.speed_mps, s0 + 0.6 * self.cruise * horizon
        stop = goal.mode == "stop" and sg <= reach  # stop there if it is within this plan's reach
        term = [sg if stop else reach, dg, 0.0 if stop else self.cruise, 0, 0, 0]  # a pass goal: drive on
        obst, mask = np.zeros((self.opt.max_obstacles, 6)), np.zeros(self.opt.max_obstacles)
        for k, o in enumerate(snap.obstacles[: self.opt.max_obstacles]):
            (so,), (do,) = fr.to_frenet([(o.x_m, o.y_m)])
            obst[k], mask[k] = [so, do, o.vx_mps, o.vy_mps, o.length_m, o.width_m], 1.0
        half = snap.ego.width_m / 2
        lane = [min(snap.road_right_m, d0 - half, dg - half), max(snap.road_left_m, d0 + half, dg + half)]
        T = lambda a: torch.as_tensor(np.asarray(a, float)[None], dtype=torch.float64)  # noqa: E731
        init = [s0, d0, v0, 0.0, snap.ego.accel_mps2, 0.0]
        with torch.no_grad():
            sol = self.opt(PlanningProblem(T(init), T(term), T(obst), T(mask), T(lane),
                                           T([max(self.cruise, v0) + 1.0, 3.0, 0.3])))
        xy, _ = fr.to_cartesian(sol.x[0].double().numpy(), sol.y[0].double().numpy())
        speed = np.maximum(sol.speed[0].double().numpy(), 0.0)
        return Plan(obs.run_id, obs.step, sol.t.double().numpy(), xy[:, 0].copy(), xy[:, 1].copy(), speed,
                    goal.x_m, goal.y_m, stop, agent=self.name)


def make(**options) -> PlannerDriven:
    return PlannerDriven(**options)
