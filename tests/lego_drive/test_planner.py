import math

import numpy as np
import pytest
import torch

from lego_drive.planner import OptimizerConfig, PlanningProblem, TrajectoryOptimizer
from lego_drive.planner.reference import osqp_convex
from lego_drive.planner.scenes import infeasible_scenes, random_scenes


def free_problem(B=3, dtype=torch.float64) -> PlanningProblem:
    """No obstacles, loose bounds: the convex part alone decides the solution."""
    init = torch.tensor([[0, 0.2, 8, 0, 0.5, 0], [0, 0, 10, 0.5, 0, 0], [0, -0.3, 6, 0, -0.5, 0.2]], dtype=dtype)[:B]
    term = torch.tensor([[55, 3.5, 9, 0, 0, 0], [50, 0, 6, 0, 0, 0], [20, 0.1, 0, 0, 0, 0]], dtype=dtype)[:B]
    return PlanningProblem(init, term, torch.zeros(B, 5, 6, dtype=dtype), torch.zeros(B, 5, dtype=dtype),
                           torch.tensor([[-20.0, 20.0]] * B, dtype=dtype), torch.tensor([[40.0, 20.0, 5.0]] * B,
                                                                                         dtype=dtype))


def test_matches_osqp_without_obstacles_or_active_bounds():
    opt = TrajectoryOptimizer(OptimizerConfig(iterations=200))
    prob = free_problem()
    sol = opt(prob)
    for i in range(prob.batch):
        ref = osqp_convex(opt.cfg, prob.init[i].numpy(), prob.term[i].numpy())
        assert ref.ok
        xy_ref = ref.xi @ opt.P.numpy().T
        err = np.abs(np.stack([sol.x[i].numpy(), sol.y[i].numpy()]) - xy_ref).max()
        assert err < 1e-3, err


def test_boundary_conditions_hold():
    opt = TrajectoryOptimizer(OptimizerConfig(iterations=60))
    prob, _ = random_scenes(32, seed=3)
    sol = opt(prob)
    assert float(sol.residuals["boundary"].max()) < 1e-4


def test_float32_and_float64_agree():
    prob, _ = random_scenes(8, seed=4)
    a = TrajectoryOptimizer(OptimizerConfig(iterations=40))(prob)
    b = TrajectoryOptimizer(OptimizerConfig(iterations=40), dtype=torch.float32)(prob.to(torch.float32))
    assert b.x.dtype == torch.float32
    assert float((a.x - b.x.double()).abs().max()) < 0.05


def test_active_constraints_are_met_on_simple_scenes():
    # a stationary car 30 m ahead in our lane and a lane change past it
    opt = TrajectoryOptimizer(OptimizerConfig(iterations=200))
    prob = free_problem(1)
    prob.init[0] = torch.tensor([0, 0, 10, 0, 0, 0], dtype=torch.float64)
    prob.term[0] = torch.tensor([60, 3.5, 10, 0, 0, 0], dtype=torch.float64)
    prob.obstacles[0, 0] = torch.tensor([30.0, 0.0, 0.0, 0.0, 4.5, 1.8], dtype=torch.float64)
    prob.obstacle_mask[0, 0] = 1.0
    prob.lane[0] = torch.tensor([-1.75, 5.25], dtype=torch.float64)
    prob.limits[0] = torch.tensor([14.0, 4.0, 0.25], dtype=torch.float64)
    sol = opt(prob)
    assert float(sol.max_violation[0]) < 0.05
    unconstrained = opt(prob, iterations=0)
    assert float(unconstrained.residuals["collision_m"][0]) > 0.05  # the constraint really was active


@pytest.mark.parametrize("projection", ["nearest", "polar"])
def test_gradients_agree_with_finite_differences(projection):
    # the nearest point's backward pass is the implicit function's at the root, so the forward
    # pass converges the projection (the default 3 Newton steps differ from it by ~1e-4 here)
    cfg = OptimizerConfig(iterations=15, collision_projection=projection, projection_newton_steps=12)
    opt = TrajectoryOptimizer(cfg)
    prob, _ = random_scenes(2, seed=5)
    term = prob.term.clone().requires_grad_(True)

    def f(tm):
        p = PlanningProblem(prob.init, tm, prob.obstacles, prob.obstacle_mask, prob.lane, prob.limits)
        s = opt(p)
        return (s.x[:, 40] ** 2 + 3 * s.y[:, 70] + s.speed[:, 20]).sum()

    f(term).backward()
    g = term.grad.clone()
    eps = 1e-6
    for i, j in [(0, 0), (0, 1), (1, 2), (1, 1)]:
        tp, tn = prob.term.clone(), prob.term.clone()
        tp[i, j] += eps
        tn[i, j] -= eps
        fd = (f(tp) - f(tn)).item() / (2 * eps)
        assert g[i, j].item() == pytest.approx(fd, rel=1e-4, abs=1e-6)


def test_infeasible_scenes_stay_finite_and_say_so():
    opt = TrajectoryOptimizer(OptimizerConfig(iterations=100))
    sol = opt(infeasible_scenes(16))
    for v in (sol.x, sol.y, sol.speed, sol.coeffs, sol.cost):
        assert torch.isfinite(v).all()
    assert (sol.residuals["collision_m"] > 0.05).all()


def test_obstacle_slots_are_checked():
    opt = TrajectoryOptimizer()
    p = free_problem(1)
    bad = PlanningProblem(p.init, p.term, torch.zeros(1, 3, 6, dtype=torch.float64), torch.zeros(1, 3,
                          dtype=torch.float64), p.lane, p.limits)
    with pytest.raises(ValueError, match="5 obstacle slots"):
        opt(bad)


@pytest.mark.slow
def test_seeded_scenes_meet_every_constraint():
    """The acceptance set: 200 seeded scenes (2-5 obstacles, lane changes, stops), default config."""
    prob, kinds = random_scenes(200, seed=0)
    assert set(kinds) == {"lane_change", "stop", "keep"}
    n_obs = prob.obstacle_mask.sum(dim=1)
    assert int(n_obs.min()) >= 2 and int(n_obs.max()) <= 5
    opt = TrajectoryOptimizer()
    start = opt(prob, iterations=0)
    # the set is not trivial: the minimum-jerk start runs into an obstacle in a good share of it
    assert float((start.residuals["collision_m"] > 0.05).double().mean()) > 0.15
    sol = opt(prob)
    share = float((sol.max_violation <= 0.05).double().mean())
    assert share >= 0.95, share
    assert float(sol.residuals["boundary"].max()) < 1e-4


@pytest.mark.slow
def test_cost_is_within_five_percent_of_ipopt_where_it_succeeds():
    from lego_drive.planner.reference import IpoptSolver

    prob, _ = random_scenes(60, seed=11)
    opt = TrajectoryOptimizer()
    start = opt(prob, iterations=0)
    active = (start.residuals["collision_m"] > 0.05).nonzero()[:, 0].tolist()  # where obstacles matter
    sol = opt(prob)
    ip = IpoptSolver(opt.cfg)
    ratios = []
    for i in active:
        r = ip.solve(*(x[i].numpy() for x in prob.tensors()), start.coeffs[i].numpy())
        if not r.ok:
            continue
        ev = opt.evaluate(torch.as_tensor(r.xi)[None], prob.take(i))
        assert float(ev.max_violation[0]) < 0.05  # IPOPT's answer is feasible too
        ratios.append(float(sol.cost[i] / ev.cost[0]))
    assert len(ratios) >= 8
    assert max(ratios) <= 1.05, ratios  # on every scene, not only in the median


@pytest.mark.slow
def test_compiled_iterations_match_eager():
    prob, _ = random_scenes(4, seed=6)
    eager = TrajectoryOptimizer(OptimizerConfig(iterations=7))
    compiled = TrajectoryOptimizer(OptimizerConfig(iterations=7), compile=True, compile_block=3)
    with torch.no_grad():
        a, b = eager(prob), compiled(prob)
    assert compiled.compiled and not eager.compiled  # it really compiled, no silent fallback
    assert float((a.coeffs - b.coeffs).abs().max()) < 1e-9


def test_the_planner_agent_comes_to_rest_at_a_red_light_instead_of_creeping():
    """At walking pace a metre or two before a red stop line the optimizer's plan from the current
    speed crept on at 0.3-0.7 m/s; the planner agent takes the oracle's braking profile there."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_protocol.snapshot import TrafficLightAhead
    from lego_drive.agents.planner import PlannerAgent

    obs = example_observation("none", 64, 48)
    snap = obs.snapshot
    slow = replace(snap.ego, speed_mps=0.6, accel_mps2=0.0)
    obs = replace(obs, snapshot=replace(snap, ego=slow, obstacles=[], traffic_lights=[TrafficLightAhead("J", 3.5, "r")]),
                  goal_hint=GoalHint(40.0, 0.0, 0.0, "pass", 0.0, np.zeros((0, 2))))
    plan = PlannerAgent()(obs)
    assert plan.stops and plan.speed_mps[30:].max() < 0.01 and plan.x_m[-1] < 3.5
    green = replace(obs, snapshot=replace(obs.snapshot, traffic_lights=[TrafficLightAhead("J", 3.5, "g")]))
    assert PlannerAgent()(green).speed_mps[-1] > 3.0  # and drives on when it turns green


def test_a_stop_nearer_than_the_car_brakes_for_comfortably_is_the_oracle_braking_profile():
    """A yield or a red light 7 m ahead at 6.7 m/s: the optimizer's 6 s minimum-jerk plan does not
    represent it (mid lane change it swung the car's heading into the oncoming lanes)."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_protocol.snapshot import TrafficLightAhead
    from lego_drive.agents.planner import PlannerAgent

    obs = example_observation("none", 64, 48)
    snap = obs.snapshot
    fast = replace(snap.ego, speed_mps=6.7, accel_mps2=0.0)
    obs = replace(obs, snapshot=replace(snap, ego=fast, obstacles=[], traffic_lights=[TrafficLightAhead("J", 9.0, "r")]),
                  goal_hint=GoalHint(40.0, 3.2, 0.0, "pass", 0.0, np.zeros((0, 2))))
    agent = PlannerAgent()
    ref = agent.oracle(obs)
    plan = agent(obs)
    assert plan.stops and np.allclose(plan.speed_mps, ref.speed_mps) and np.allclose(plan.y_m, ref.y_m)
    assert (ref.method, plan.method) == ("rules", "braking")  # and the plan says so
    far = replace(obs, snapshot=replace(obs.snapshot, traffic_lights=[TrafficLightAhead("J", 35.0, "r")]))
    planned = agent(far)
    assert len(planned.t_s) != len(agent.oracle(far).t_s)  # the optimizer's own plan (its own time grid)
    assert planned.method == "optimizer" and (planned.run_id, planned.step) == (obs.run_id, obs.step)


def test_plan_from_a_snapshot_and_a_target_is_the_observation_plan():
    """`plan(snapshot, target, kind)` is what `__call__` does with the goal hint, less the ids; a lane
    change due within the horizon is planned in two pieces, and says so."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_drive.agents.planner import PlannerAgent

    obs = example_observation("none", 64, 48)
    obs = replace(obs, snapshot=replace(obs.snapshot, obstacles=[], traffic_lights=[]),
                  goal_hint=GoalHint(30.0, 3.2, 0.0, "pass", 0.0, np.zeros((0, 2))), atomic_command="lane_left")
    agent = PlannerAgent()
    via_obs = agent(obs)
    direct = agent.plan(obs.snapshot, obs.goal_hint, "lane_left")
    assert np.array_equal(via_obs.x_m, direct.x_m) and np.array_equal(via_obs.speed_mps, direct.speed_mps)
    assert direct.run_id == "" and via_obs.run_id == obs.run_id
    assert via_obs.method == "two_piece"  # due about 3 s into the plan at 5 m/s
    keep = agent.plan(obs.snapshot, obs.goal_hint, "keep_lane")  # the same point, not a lane change: one piece
    assert keep.method == "optimizer"


def _drives_on(speed_mps: float):
    """A planner that drives straight on at `speed_mps` whatever is in the way: a NeuralPlanner whose
    few iterations did not keep clear of someone, as one did on `test`."""
    from types import SimpleNamespace

    def plan(prob):
        t = torch.linspace(0.0, 6.0, 61, dtype=torch.float64)
        s = prob.init[:, :1] + speed_mps * t[None]
        return SimpleNamespace(t=t, x=s, y=prob.init[:, 1:2].expand_as(s), speed=torch.full_like(s, speed_mps),
                               max_violation=torch.zeros(len(s), dtype=torch.float64))
    return plan


def _person_ahead(ego_speed_mps: float, gap_m: float, person_speed_mps: float):
    """(snapshot, pass target 40 m ahead, person): someone in the lane `gap_m` before the bumper,
    walking away at `person_speed_mps`, the car at `ego_speed_mps`, nothing else about."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_protocol.snapshot import Obstacle

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=ego_speed_mps, accel_mps2=0.0)
    front = ego.length_m - ego.rear_overhang_m
    person = Obstacle("p0", "pedestrian", front + gap_m, 0.0, 0.0, person_speed_mps, 0.0, 0.5, 0.5, False)
    snap = replace(obs.snapshot, ego=ego, obstacles=[person], traffic_lights=[])
    return snap, GoalHint(40.0, 0.0, 0.0, "pass", 0.0, np.zeros((0, 2))), person


def test_a_trajectory_that_comes_too_near_a_person_is_not_driven_the_rules_plan_is():
    """Someone walking ahead in the lane at 1 m/s, 3 m before the bumper: a trajectory that drives on
    at 5 m/s would hit them; the planner agent drives the oracle rules' plan instead, and says so.
    Walking on the sidewalk beside the lane they are no reason to, and `check_people` off drives it."""
    from dataclasses import replace

    from lego_drive.agents.planner import PlannerAgent, PlannerAgentConfig

    snap, target, walker = _person_ahead(5.0, 3.0, 1.0)
    agent = PlannerAgent(planner=_drives_on(5.0))
    plan = agent.plan(snap, target, "keep_lane")
    ref = agent.oracle.plan(snap, target)
    assert plan.method == "yield" and np.array_equal(plan.speed_mps, ref.speed_mps)
    assert agent.oracle.person_conflict(snap, plan) is None and plan.speed_mps[-1] < 1.5  # behind them, at their pace
    blind = PlannerAgent(planner=_drives_on(5.0), config=PlannerAgentConfig(check_people=False)).plan(snap, target)
    assert blind.method == "neural" and agent.oracle.person_conflict(snap, blind) is not None
    aside = replace(snap, obstacles=[replace(walker, y_m=6.0)])  # on the sidewalk, 6 m to the side
    assert agent.plan(aside, target, "keep_lane").method == "neural"


def test_where_the_rules_plan_comes_too_near_a_person_too_the_one_that_drives_less_far_is_kept():
    """Someone walking towards the car in its lane: a rules' plan at 2 m/s (passing slowly, as the
    rules do beside a crowd) comes too near them, and so do a trajectory at 5 m/s and one at 1 m/s.
    Of the rules' plan and the trajectory the one that drives less far over the next second is driven."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import Plan
    from lego_protocol.snapshot import Obstacle
    from lego_drive.agents.planner import PlannerAgent, _driven_m

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=2.0, accel_mps2=0.0)
    towards = Obstacle("p0", "pedestrian", ego.length_m + 4.0, 0.0, 0.0, -1.2, 0.0, 0.5, 0.5, False)
    snap = replace(obs.snapshot, ego=ego, obstacles=[towards], traffic_lights=[])

    def straight(speed_mps: float, method: str) -> Plan:
        t = np.linspace(0.0, 6.0, 61)
        return Plan("", 0, t, speed_mps * t, np.zeros_like(t), np.full_like(t, speed_mps), method=method)

    agent = PlannerAgent()
    ref = straight(2.0, "rules")
    assert agent.oracle.person_conflict(snap, ref) is not None
    fast, slow = straight(5.0, "neural"), straight(1.0, "neural")
    assert agent._clear_of_people(snap, fast, ref).method == "yield"  # the rules' 2 m/s: less ground
    kept = agent._clear_of_people(snap, slow, ref)
    assert kept is slow and _driven_m(slow, 1.0) < _driven_m(ref, 1.0)


def test_following_a_person_nearer_than_the_rules_gap_is_at_the_rules_pace():
    """Someone walking ahead in the lane at 1 m/s, 2.5 m before the bumper, the car at 1.5 m/s: a
    trajectory easing to 0.9 m/s over its 6 s never reaches them as they walk, but closes the gap the
    rules follow at (3 m + 1.2 s x speed) and would meet them if they stopped (Berlin, on `test`).
    The rules' plan, which takes their pace at once, is driven; farther back, beside the lane, or with
    `follow_people_by_rules` off, the trajectory is. Someone standing is not followed (a person waiting
    at a corner beside a right turn's path held the car for 20 s, on `test`): `person_conflict` keeps
    the car clear of them."""
    from dataclasses import replace

    from lego_protocol.messages import Plan
    from lego_drive.agents.planner import PlannerAgent, PlannerAgentConfig, _driven_m

    snap, target, walker = _person_ahead(1.5, 2.5, 1.0)
    t = np.linspace(0.0, 6.0, 61)
    v = 1.5 - 0.1 * t
    easing = Plan("", 0, t, 1.5 * t - 0.05 * t ** 2, np.zeros_like(t), v, method="neural")
    agent = PlannerAgent()
    ref = agent.oracle.plan(snap, target)
    assert agent.oracle.person_conflict(snap, easing) is None and _driven_m(easing, 1.0) > _driven_m(ref, 1.0)
    assert agent._clear_of_people(snap, easing, ref).method == "yield"
    off = PlannerAgent(config=PlannerAgentConfig(follow_people_by_rules=False))
    assert off._clear_of_people(snap, easing, ref) is easing
    assert agent.oracle.person_followed_near(snap, easing)
    assert not agent.oracle.person_followed_near(replace(snap, obstacles=[replace(walker, vx_mps=0.0)]), easing)
    for far in (replace(walker, x_m=walker.x_m + 3.0), replace(walker, y_m=4.0)):
        moved = replace(snap, obstacles=[far])
        assert agent._clear_of_people(moved, easing, agent.oracle.plan(moved, target)) is easing


def test_a_trajectory_that_crosses_its_pass_goal_a_lane_over_is_planned_to_the_goal():
    """A turn's goal 3.2 m to the left, 15 m ahead: a trajectory that keeps its lateral place (as the
    6 s minimum-jerk move does, leaving a turn with its heading still off the road) would cross the
    goal a lane over, where the judge counts a miss. The planner agent plans to the goal first (two
    pieces) and passes it in its lane; a goal the trajectory crosses within `pass_miss_m` is left."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_drive.agents.planner import PlannerAgent, PlannerAgentConfig

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=5.0, accel_mps2=0.0)
    snap = replace(obs.snapshot, ego=ego, obstacles=[], traffic_lights=[])
    goal = GoalHint(15.0, 3.2, 0.0, "pass", 0.0, np.zeros((0, 2)))
    agent = PlannerAgent(planner=_drives_on(5.0))
    plan = agent.plan(snap, goal, "turn_left")
    assert plan.method == "two_piece"
    y_at_goal = float(np.interp(goal.x_m, plan.x_m, plan.y_m))
    assert abs(y_at_goal - goal.y_m) < 0.5, y_at_goal
    assert agent.plan(snap, replace(goal, y_m=0.6), "turn_left").method == "neural"  # crossed 0.6 m off it
    aside = replace(goal, y_m=18.0)  # no lane's reach (a goal network's point on test): not driven to
    assert agent.plan(snap, aside, "turn_left").method == "neural"
    off = PlannerAgent(planner=_drives_on(5.0), config=PlannerAgentConfig(pass_miss_m=0.0))
    assert off.plan(snap, goal, "turn_left").method == "neural"
    stop = replace(goal, mode="stop")  # a stop's goal is the plan's end, not a line crossed on the way
    assert agent.plan(snap, stop, "turn_left").method != "two_piece"


def test_the_oracle_stands_behind_a_car_at_an_angle_whose_corner_is_in_its_path_not_one_beside_it():
    """A car standing at 40 degrees ahead (waiting to turn inside a junction) with its centre 2.8 m to
    the side, wider than the two half widths and the margin, and its rear corner in the car's path:
    it is the car's leader, stood for short of that corner. Moved out until the
    corner is beside the path, within the margin but outside the car's width, it is driven past."""
    from dataclasses import replace

    from lego_protocol import geometry as geo
    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_protocol.snapshot import Obstacle
    from lego_drive.agents.oracle import OracleAgent

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=5.0, accel_mps2=0.0)
    free = replace(obs, snapshot=replace(obs.snapshot, ego=ego, obstacles=[], traffic_lights=[]),
                   goal_hint=GoalHint(60.0, 0.0, 0.0, "pass", 0.0, np.zeros((0, 2))))
    oracle, front = OracleAgent(), ego.length_m - ego.rear_overhang_m

    def with_car(y_m):
        car = Obstacle("t0", "car", 20.0, y_m, 0.7, 0.0, 0.0, 4.5, 1.8, False)
        corners = geo.box_corners(car.x_m, car.y_m, car.heading_rad, car.length_m, car.width_m)
        return replace(free, snapshot=replace(free.snapshot, obstacles=[car])), corners

    assert oracle(free).speed_mps[-1] > 5.0
    angled, corners = with_car(2.8)
    assert abs(2.8) > (1.8 + ego.width_m) / 2 + oracle.cfg.leader_lateral_margin_m  # its centre is clear
    assert corners[:, 1].min() < ego.width_m / 2  # its corner is not
    plan = oracle(angled)
    assert plan.speed_mps[-1] < 0.05
    assert plan.x_m.max() + front < corners[:, 0].min() - 0.25  # at rest, its bumper short of that corner
    beside, corners = with_car(3.4)
    assert ego.width_m / 2 < corners[:, 1].min() < ego.width_m / 2 + oracle.cfg.leader_lateral_margin_m
    assert oracle(beside).speed_mps[-1] > 5.0


def test_the_oracle_follows_its_lane_to_a_goal_beside_it_that_faces_the_other_way():
    """A turn back along a dual carriageway (berlin-a10's 'left' at the end of 225981818#3): its
    goal lies 5.5 m across the median from the lane that leads to it, facing back. Read as a goal
    beside the lane, the rules moved over to it through the median's lamp posts, 1.2 s in; facing
    the other way, it is no goal beside the lane, which is followed. Facing the lane's way, the same
    point is moved over to, as before."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint
    from lego_drive.agents.oracle import OracleAgent

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=8.0, accel_mps2=0.0)
    snap = replace(obs.snapshot, ego=ego, obstacles=[], traffic_lights=[])
    oracle = OracleAgent()

    def plan(heading_rad):
        return oracle(replace(obs, snapshot=snap, goal_hint=GoalHint(40.0, 5.5, heading_rad, "pass", 0.0,
                                                                   np.zeros((0, 2)))))

    back, along = plan(math.pi), plan(0.0)
    assert np.abs(back.y_m).max() < 0.3
    assert along.y_m.max() > 4.0
