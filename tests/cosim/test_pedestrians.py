"""People walking (SUMO's striping model on a net's sidewalks and crossings): seeded demand, in the
snapshot and the frame, hit as an infraction, yielded to by the oracle."""
from dataclasses import replace

import numpy as np
import pytest

from cosim import labels as L
from cosim.episode import Episode, EpisodeConfig, plan_to_world, seed_streams
from cosim.infractions import PENALTY_FACTORS
from cosim.world import EgoPose
from lego_protocol.commands import parse_steps
from lego_protocol.messages import Plan
from sumo_scenarios.demand import PEDESTRIANS_PER_SIDEWALK_KM, pedestrian_walks, routes_xml, sidewalk_edges


def test_walks_are_seeded_scaled_by_traffic_and_only_where_there_are_sidewalks(town_assets):
    down, motorway = town_assets("downtown").netmap, town_assets("highway").netmap
    assert sidewalk_edges(down) and not sidewalk_edges(motorway)
    assert pedestrian_walks(motorway, "dense", seed_streams(0)["pedestrians"], 100.0) == []
    assert pedestrian_walks(down, "empty", seed_streams(0)["pedestrians"], 100.0) == []
    a = pedestrian_walks(down, "medium", seed_streams(3)["pedestrians"], 100.0)
    assert a == pedestrian_walks(down, "medium", seed_streams(3)["pedestrians"], 100.0)
    dense = pedestrian_walks(down, "dense", seed_streams(3)["pedestrians"], 100.0)
    ratio = PEDESTRIANS_PER_SIDEWALK_KM["dense"] / PEDESTRIANS_PER_SIDEWALK_KM["medium"]
    assert 0.7 * ratio < len(dense) / len(a) < 1.3 * ratio
    assert all(f != t and f in sidewalk_edges(down) and t in sidewalk_edges(down) for _, f, t, _ in a)
    xml = routes_xml(down, [(5.0, "car", "J00_J10", "J10_J20")], [], a)
    departs = [float(x.split('depart="')[1].split('"')[0]) for x in xml.splitlines() if 'depart="' in x]
    assert departs == sorted(departs)  # SUMO reads a route file in time order: people and cars interleaved


def _start(town_assets, traffic="dense", seed=0, command="Keep the lane"):
    cfg = EpisodeConfig(town="downtown", command=command, traffic=traffic, seed=seed)
    return Episode.start(cfg, town_assets("downtown"), parse_steps(command))


def _onto_nearest_person(w, speed_mps: float):
    """Put the ego's body centre onto the nearest person it can stand over without touching what
    lines the street (the houses, trees and lamp posts beside the sidewalks); returns the person."""
    c = w.ego_params.centre_m
    for person in sorted(w.persons(), key=lambda p: np.hypot(p.x_m - w.ego.x_m, p.y_m - w.ego.y_m)):
        w.set_ego(EgoPose(person.x_m - c * np.cos(w.ego.yaw_rad), person.y_m - c * np.sin(w.ego.yaw_rad),
                          w.ego.yaw_rad, speed_mps))
        if not w.ego_static_hits():
            return person
    raise AssertionError("nobody to stand over")


def test_nobody_walks_when_the_episode_says_so(town_assets):
    cfg = EpisodeConfig(town="downtown", command="Keep the lane", traffic="dense", seed=4, pedestrians=False)
    ep = Episode.start(cfg, town_assets("downtown"), parse_steps(cfg.command))
    try:
        assert ep.world.persons() == [] and ep.world.road_users() == ep.world.vehicles()
    finally:
        ep.close()


def test_same_seed_same_people(town_assets):
    where = []
    for _ in range(2):
        ep = _start(town_assets, seed=4)
        try:
            where.append([(p.id, round(p.x_m, 6), round(p.y_m, 6), p.road_id) for p in ep.world.persons()])
        finally:
            ep.close()
    assert len(where[0]) > 40 and where[0] == where[1]


def test_a_person_in_view_is_drawn_and_labelled_pedestrian(town_assets):
    from cosim.preview import preview

    from cosim.render import Renderer
    from lego_protocol.camera import CameraModel

    a = town_assets("downtown")
    pv = preview(a, "Keep the lane", "dense", "day", 1, 640, 480)
    people = [v for v in pv.vehicles if v.cls == "pedestrian"]
    assert people
    p = people[0]  # seen from 6 m behind, along the way they walk
    pose = (p.x_m - 6.0 * np.cos(p.yaw_rad), p.y_m - 6.0 * np.sin(p.yaw_rad), p.yaw_rad)
    frame = Renderer(a.scene, CameraModel.front(640, 480), "day", cache=a.render_cache).render(pose, pv.vehicles)
    assert (frame.labels == L.PEDESTRIAN).sum() > 500
    ep = _start(town_assets, seed=2)  # two people on the sidewalk beside the spawn
    try:
        people = [o for o in ep.world.snapshot().obstacles if o.cls == "pedestrian"]
    finally:
        ep.close()
    assert people and all(abs(o.y_m) > 3.0 and not o.parked for o in people)  # beside the lane, walking


def test_hitting_a_person_is_a_pedestrian_collision_at_half_the_score(town_assets):
    ep = _start(town_assets)
    try:
        w = ep.world
        person = _onto_nearest_person(w, 3.0)  # the ego's body centre onto the person, driving at 3 m/s
        t = np.linspace(0.0, 6.0, 13)
        on = Plan("t", 0, t, 3.0 * t, np.zeros_like(t), np.full_like(t, 3.0))
        out = ep.step(plan_to_world(on, w.ego, w.sim_time_s, False))
        assert out.termination == "collision" and out.infractions["collisions_pedestrian"] >= 1
        assert person.id in ep.collided_with and ep.infractions.collisions_vehicle == 0
        assert ep.infractions.penalty() == pytest.approx(PENALTY_FACTORS["collisions_pedestrian"] **
                                                         ep.infractions.collisions_pedestrian)
    finally:
        ep.close()


def _free_road(speed_mps: float = 8.0):
    """An observation of an empty straight road, the car at `speed_mps`, a pass goal 60 m on."""
    from lego_protocol.examples import example_observation
    from lego_protocol.messages import GoalHint

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=speed_mps, accel_mps2=0.0)
    return replace(obs, snapshot=replace(obs.snapshot, ego=ego, obstacles=[], traffic_lights=[]),
                   goal_hint=GoalHint(60.0, 0.0, 0.0, "pass", 0.0, np.zeros((0, 2))))


def test_the_oracle_stops_for_a_person_in_its_lane_and_yields_to_one_crossing():
    from lego_drive.agents.oracle import OracleAgent
    from lego_protocol.snapshot import Obstacle

    free = _free_road()
    fast = free.snapshot.ego
    oracle = OracleAgent()
    assert oracle(free).speed_mps[-1] > 5.0
    standing = Obstacle("p1", "pedestrian", 25.0, 0.0, 1.57, 0.0, 0.0, 0.5, 0.6, False)
    plan = oracle(replace(free, snapshot=replace(free.snapshot, obstacles=[standing])))
    front = fast.length_m - fast.rear_overhang_m
    assert plan.speed_mps[-1] < 0.05 and plan.x_m.max() + front < 25.0 - 0.5  # at rest, its bumper short of them
    crossing = Obstacle("p2", "pedestrian", 22.0, -4.0, 1.57, 0.0, 1.4, 0.5, 0.6, False)  # walking into the lane
    yielding = oracle(replace(free, snapshot=replace(free.snapshot, obstacles=[crossing])))
    assert yielding.speed_mps.min() < 1.0 and yielding.x_m.max() + front < 22.0
    kerb = Obstacle("p3", "pedestrian", 22.0, -6.0, 0.0, 1.4, 0.0, 0.5, 0.6, False)  # walking along the kerb
    assert oracle(replace(free, snapshot=replace(free.snapshot, obstacles=[kerb]))).speed_mps[-1] > 5.0


def test_the_oracle_stands_for_a_person_nearer_than_the_standstill_gap_and_follows_a_vehicle_there():
    """Someone walking away at 0.3 m/s, 0.5 m before the bumper of a car doing 1 m/s: the rules
    stand the car (a leader that near is otherwise followed at its speed); a bike there is followed."""
    from lego_drive.agents.oracle import OracleAgent
    from lego_protocol.snapshot import Obstacle

    free = _free_road()
    ego = replace(free.snapshot.ego, speed_mps=1.0, accel_mps2=0.0)
    front = ego.length_m - ego.rear_overhang_m
    walker = Obstacle("p1", "pedestrian", front + 0.5 + 0.25, 0.0, 0.0, 0.3, 0.0, 0.5, 0.5, False)
    near = replace(free, snapshot=replace(free.snapshot, ego=ego, obstacles=[walker]))
    plan = OracleAgent()(near)
    assert plan.speed_mps[-1] < 0.05 and plan.x_m.max() + front < walker.x_m - 0.25  # at rest, short of them
    bike = replace(walker, id="b1", cls="bike", length_m=1.8, width_m=0.6, x_m=front + 0.5 + 0.9)
    followed = OracleAgent()(replace(near, snapshot=replace(near.snapshot, obstacles=[bike])))
    assert followed.speed_mps[-1] > 0.25  # at its pace


def test_the_snapshot_lists_the_crossings_ahead_with_the_people_on_them(town_assets):
    """`Snapshot.crossings`: those the lane line runs over, nearest first, each counting at least
    everyone SUMO walks on it; a car stopped before a crosswalk sees it just ahead of its bumper."""
    from cosim.crosswalks import people_on

    for seed in range(8):
        ep = _start(town_assets, seed=seed)
        w = ep.world
        busy = [b for b in w.crossing_boxes() if any(p.road_id == b.edge_id for p in w.persons())]
        if busy:
            break
        ep.close()
    else:
        pytest.fail("no one on a crossing in eight seeds of a dense downtown")
    try:
        snap = w.snapshot()
        assert [c.distance_m for c in snap.crossings] == sorted(c.distance_m for c in snap.crossings)
        for c in snap.crossings:
            box = next(b for b in w.crossing_boxes() if b.edge_id == c.crossing_id)
            assert c.people == people_on(box, w.persons()) >= sum(p.road_id == box.edge_id for p in w.persons())
    finally:
        ep.close()
    from cosim.closed_loop import run_episode
    from cosim.transport import InProcTransport
    from lego_drive.agents import make_agent

    seen = []
    cfg = EpisodeConfig(town="downtown", command="Stop before the crosswalk", traffic="medium", seed=0)
    r = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("downtown"),
                    on_observation=lambda obs: seen.append(obs.snapshot)).to_dict()
    assert r["success"], r["termination"]
    last = seen[-1].crossings[0]
    assert last.crossing_id == r["goal"]["landmark"]
    # the goal's bumper is 1.5 m short of the stripes, and the last frame is at most 0.5 s before the
    # car stood there
    assert 1.3 < last.distance_m < 1.5 + 1.5


def test_the_oracle_keeps_clear_of_a_person_standing_beside_a_turn_and_stands_at_a_stop_goal_it_reached():
    from lego_drive.agents.oracle import OracleAgent
    from lego_protocol.messages import GoalHint
    from lego_protocol.snapshot import Obstacle

    free = _free_road(speed_mps=0.0)
    oracle = OracleAgent()
    turn = replace(free, goal_hint=GoalHint(8.0, -20.0, -1.57, "pass", 0.0, np.zeros((0, 2))))  # a sharp right
    assert oracle(turn).speed_mps.max() > 2.0
    # standing still at the car's right rear door, where a right turn's body sweeps: no leader, yet in the way
    beside = Obstacle("p1", "pedestrian", 0.5, -1.3, 0.0, 0.0, 0.0, 0.5, 0.6, False)
    held = oracle(replace(turn, snapshot=replace(turn.snapshot, obstacles=[beside])))
    assert held.speed_mps.max() < 0.3 and held.stops
    ahead = Obstacle("p2", "pedestrian", 12.0, 6.0, 0.0, 0.0, 0.0, 0.5, 0.6, False)  # well clear: no matter
    assert oracle(replace(turn, snapshot=replace(turn.snapshot, obstacles=[ahead]))).speed_mps.max() > 2.0
    # a stop goal half a metre on, the car all but standing: it stands (it crept for seconds before)
    ego = free.snapshot.ego
    near = replace(free, snapshot=replace(free.snapshot, ego=replace(ego, speed_mps=0.2)),
                   goal_hint=GoalHint(ego.centre_offset_m + 0.6, 0.1, 0.0, "stop", 0.0, np.zeros((0, 2))))
    settled = oracle(near)
    assert settled.stops and settled.speed_mps[5:].max() == 0.0
    far = replace(near, goal_hint=replace(near.goal_hint, x_m=ego.centre_offset_m + 3.0))
    assert oracle(far).speed_mps.max() > 0.5  # three metres short it drives on to the goal


def test_the_oracle_waits_short_of_a_crossing_people_are_on_and_clears_one_it_is_on():
    from lego_drive.agents.oracle import OracleAgent
    from lego_protocol.snapshot import CrossingAhead

    free = _free_road()
    ego = free.snapshot.ego
    oracle = OracleAgent()

    def with_crossing(distance_m, people, speed_mps=8.0):
        snap = replace(free.snapshot, ego=replace(ego, speed_mps=speed_mps),
                       crossings=[CrossingAhead("c0", distance_m, 4.0, people)])
        return oracle(replace(free, snapshot=snap))

    empty = with_crossing(20.0, 0)
    assert empty.speed_mps[-1] > 5.0 and not empty.stops  # nobody on it: on through
    busy = with_crossing(20.0, 2)
    assert busy.stops and busy.speed_mps[-1] < 0.05
    # the rear axle moves as the bumper does: the bumper stops the margin short of the crossing
    assert busy.x_m.max() <= 20.0 - oracle.cfg.crossing_margin_m + 0.05
    on_it = with_crossing(-1.0, 1, speed_mps=2.0)  # already on it: the car clears it
    assert on_it.speed_mps[-1] > 2.0 and not on_it.stops
    late = with_crossing(3.0, 1, speed_mps=10.0)  # 3 m ahead at 10 m/s: no stop short of it, drive on
    assert late.speed_mps.min() > 5.0


@pytest.mark.sim
@pytest.mark.parametrize("command", ["Go straight at the intersection", "Turn right at the next intersection",
                                     "Stop at the bus stop"])
def test_the_oracle_hits_nobody_in_a_busy_downtown(town_assets, command):
    from cosim.closed_loop import run_episode
    from cosim.transport import InProcTransport
    from lego_drive.agents import make_agent

    for seed in (0, 1):
        cfg = EpisodeConfig(town="downtown", command=command, traffic="dense", seed=seed)
        r = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("downtown")).to_dict()
        assert r["infractions"]["collisions_pedestrian"] == 0, (command, seed, r["collided_with"] if
                                                                 "collided_with" in r else "")
        assert r["termination"] != "error", r["error"]


def test_a_person_walking_into_the_standing_car_is_not_its_collision(town_assets):
    """Standing (below STANDING_MPS), the car does not hit anyone: the person walked into it."""
    ep = _start(town_assets)
    try:
        w = ep.world
        _onto_nearest_person(w, 0.0)
        t = np.linspace(0.0, 6.0, 13)
        stand = Plan("t", 0, t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), stops=True)
        out = ep.step(plan_to_world(stand, w.ego, w.sim_time_s, True))
        assert out.termination == "" and out.infractions.get("collisions_pedestrian", 0) == 0
        assert ep.infractions.collisions_pedestrian == 0
    finally:
        ep.close()


def test_driving_onto_a_crossing_someone_is_on_is_not_yielding(town_assets):
    """The ego's body put on a crossing a person walks on, away from them: one infraction (not two
    for staying there), no collision."""
    for seed in range(8):
        ep = _start(town_assets, seed=seed)
        w = ep.world
        on = [p for p in w.persons() if w.nm.lanes.get(p.road_id + "_0") and
              w.nm.lanes[p.road_id + "_0"].function == "crossing"]
        if on:
            break
        ep.close()
    else:
        pytest.fail("no one on a crossing in eight seeds of a dense downtown")
    try:
        person = on[0]
        ln = w.nm.lanes[person.road_id + "_0"]
        a, b = ln.shape[0], ln.shape[-1]
        # the end of the crossing farther from the person, the car across it (along the road)
        far = a if np.hypot(*(a - (person.x_m, person.y_m))) > np.hypot(*(b - (person.x_m, person.y_m))) else b
        across = (b - a) / np.hypot(*(b - a))
        spot = far - 1.2 * across * (1 if far is b else -1)
        yaw = float(np.arctan2(across[0], -across[1]))
        c = w.ego_params.centre_m
        w.set_ego(EgoPose(spot[0] - c * np.cos(yaw), spot[1] - c * np.sin(yaw), yaw, 0.0))
        t = np.linspace(0.0, 6.0, 13)
        stand = Plan("t", 0, t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), stops=True)
        events = []
        for _ in range(3):
            out = ep.step(plan_to_world(stand, w.ego, w.sim_time_s, True))
            events += out.events
            assert out.termination == "", out
        assert [e for e in events if e[0] == "crossing_not_yielded"] == [("crossing_not_yielded", person.road_id)]
        assert ep.infractions.crossing_not_yielded == 1 and ep.infractions.collisions_pedestrian == 0
        # (moved onto the junction, the car may also have crossed a stop line at red)
        assert ep.infractions.penalty() == pytest.approx(PENALTY_FACTORS["crossing_not_yielded"] *
                                                         PENALTY_FACTORS["red_light_runs"] ** ep.infractions.red_light_runs)
    finally:
        ep.close()


def test_stop_before_the_crosswalk_is_grounded_short_of_it_and_driven(town_assets):
    """`stop_crossing`: the front bumper 1.5 m before the next crosswalk on the way; a town without
    crosswalks says so before anything starts."""
    from cosim.annotate import STOP_BEFORE_CROSSING_M, EgoOnMap, _Path, crossings_ahead, ground
    from cosim.closed_loop import run_episode
    from cosim.scenario import plan_steps
    from cosim.transport import InProcTransport
    from lego_drive.agents import make_agent
    from lego_protocol.commands import CommandError, parse_atomic

    assets = town_assets("downtown")
    cmd = parse_atomic("Stop before the crosswalk")
    assert cmd.kind == "stop_crossing" and cmd.mode == "stop"
    sc = plan_steps(assets.scene, [cmd], seed_streams(0)["scenario"])
    ego = EgoOnMap(sc.spawn_lane, sc.spawn_pos_m, list(sc.route))
    goal = ground(cmd, assets.scene, ego, [])
    ahead = crossings_ahead(assets.netmap, _Path(assets.scene, ego, ego.route))
    s_goal, d_goal = _Path(assets.scene, ego, ego.route).project(goal.point)
    # the first crosswalk on the way that leaves room to stop before it
    s_cross, edge, width = next(c for c in ahead if c[0] - c[2] / 2 - STOP_BEFORE_CROSSING_M - ego.length_m / 2 >= 8.0)
    assert goal.landmark_id == edge and abs(d_goal) < 0.1
    assert s_cross - width / 2 - (s_goal + ego.length_m / 2) == pytest.approx(STOP_BEFORE_CROSSING_M, abs=0.05)
    with pytest.raises(CommandError, match="no pedestrian crossings"):
        plan_steps(town_assets("highway").scene, [cmd], seed_streams(0)["scenario"])
    r = run_episode(EpisodeConfig(town="downtown", command="Let the pedestrians cross", traffic="medium", seed=0),
                    InProcTransport(make_agent("oracle")), assets).to_dict()
    assert r["steps"] == ["stop_crossing"] and r["success"] and r["paper_type"] == "I", r["termination"]


@pytest.mark.sim
def test_the_road_users_read_each_step_are_what_subscribing_to_everyone_gives(town_assets):
    """Everyone's state, read with getters when asked (`World._vehicle_results`, `_person_results`), is
    at every step of a dense downtown drive what a subscription to each road user reports; and the
    ego's context subscription, which the per-step collision tests read (`World._near_results`),
    holds every vehicle and person within 30 m of the ego's body centre (the widest test that reads
    it) with the same values."""
    from cosim.closed_loop import EpisodeRunner
    from cosim.transport import InProcTransport
    from lego_drive.agents import make_agent

    cfg = EpisodeConfig(town="downtown", command="Turn right at the next intersection", traffic="dense", seed=1,
                        max_sim_s=25.0)
    ep = Episode.start(cfg, town_assets("downtown"), parse_steps(cfg.command))
    seen = {"vehicles": 0, "people": 0, "steps": 0}

    def within(results, c, pos):
        return {k for k, r in results.items() if pos in r and np.hypot(r[pos][0] - c[0], r[pos][1] - c[1]) < 30.0}

    def subscribe(w, vehicles, people):  # the test's own subscriptions: what reading everyone gave before
        for vid in vehicles:
            if vid != "ego":
                w.sumo.vehicle.subscribe(vid, w._vars)
        for pid in people:
            w.sumo.person.subscribe(pid, w._person_vars)

    def check(w, _renderer, _goal):
        subscribe(w, w.sumo.simulation.getDepartedIDList(), w.sumo.simulation.getDepartedPersonIDList())
        assert w._vehicle_results() == w.sumo.vehicle.getAllSubscriptionResults(), w.sim_time_s
        assert w._person_results() == w.sumo.person.getAllSubscriptionResults(), w.sim_time_s
        pos, c = w.sumo.constants.VAR_POSITION, w.ego_centre()
        near_v, near_p = w._near_results()
        assert near_v is not w._vehicle_results()  # the context subscription, not everyone's
        all_v, all_p = within(w._vehicle_results(), c, pos), within(w._person_results(), c, pos)
        assert all_v == within(near_v, c, pos) and all_p == within(near_p, c, pos), w.sim_time_s
        assert all(near_v[k] == w._vehicle_results()[k] for k in all_v)
        assert all(near_p[k] == w._person_results()[k] for k in all_p)
        seen["vehicles"] += len(all_v)
        seen["people"] += len(all_p)
        seen["steps"] += 1

    try:
        subscribe(ep.world, ep.world.sumo.vehicle.getIDList(), ep.world.sumo.person.getIDList())
        EpisodeRunner(ep, InProcTransport(make_agent("oracle")), on_step=check).run()
    finally:
        ep.close()
    assert seen["steps"] > 50 and seen["vehicles"] > seen["steps"] and seen["people"] > seen["steps"], seen


def test_the_snapshot_reads_in_full_only_the_road_users_near_and_sees_what_reading_everyone_gives(town_assets):
    """`World.persons_near` and `vehicles_near` (the snapshot's readers: everyone's position, the
    rest only for those near) give at every step of a dense downtown drive what filtering
    `persons()` and `vehicles()` gives, and the snapshot's obstacles and crossings are the same
    whether or not everyone was read first; most people are not read in full."""
    from cosim.closed_loop import EpisodeRunner
    from cosim.transport import InProcTransport
    from lego_drive.agents import make_agent

    cfg = EpisodeConfig(town="downtown", command="Turn right at the next intersection", traffic="dense", seed=3,
                        max_sim_s=20.0)
    ep = Episode.start(cfg, town_assets("downtown"), parse_steps(cfg.command))
    seen = {"steps": 0, "obstacles": 0, "crossing_people": 0, "read": 0, "walking": 0}

    def check(w, _renderer, _goal):
        xy = np.array([w.ego.x_m, w.ego.y_m])
        first = w.snapshot()
        if "persons" not in w._step_cache:  # nobody else read everyone this step
            seen["read"] += len(w._step_cache.get("persons_rows", {}))
            seen["walking"] += len(w._step_cache.get("persons_xy", {}))
        near_p, near_v = w.persons_near(xy, 30.0), w.vehicles_near(xy, 30.0)
        everyone_p, everyone_v = w.persons(), w.vehicles()
        assert near_p == [q for q in everyone_p if np.hypot(q.x_m - xy[0], q.y_m - xy[1]) <= 30.0], w.sim_time_s
        assert near_v == [v for v in everyone_v if np.hypot(v.x_m - xy[0], v.y_m - xy[1]) <= 30.0], w.sim_time_s
        again = w.snapshot()
        assert first.obstacles == again.obstacles and first.crossings == again.crossings, w.sim_time_s
        seen["steps"] += 1
        seen["obstacles"] += len(first.obstacles)
        seen["crossing_people"] += sum(c.people for c in first.crossings)

    try:
        EpisodeRunner(ep, InProcTransport(make_agent("oracle")), on_step=check).run()
    finally:
        ep.close()
    assert seen["steps"] > 50 and seen["obstacles"] > 2 * seen["steps"] and seen["crossing_people"] > 0, seen
    assert seen["read"] < seen["walking"] / 2, seen


def test_a_person_cleared_from_under_the_car_at_its_start_is_in_no_observation(town_assets, monkeypatch):
    """The spawn takes out whoever stands where the car is put; the first observation must not list
    them (reading libsumo's subscriptions, it did: they hold the last step's results of a person
    removed since, 77 of 3630 episodes of the regression and generated suites)."""
    from cosim.world import SPAWN_PERSON_CLEAR_M, World

    cleared = []
    clear = World._clear_people_under_ego

    def recording(self, margin_m=SPAWN_PERSON_CLEAR_M):
        cleared.extend(p.id for p in self._people_on_ego(margin_m))
        clear(self, margin_m)
    monkeypatch.setattr(World, "_clear_people_under_ego", recording)
    cfg = EpisodeConfig(town="grid", command="Turn right at the next intersection", traffic="dense", seed=1)
    ep = Episode.start(cfg, town_assets("grid"), parse_steps(cfg.command))
    try:
        w = ep.world
        assert cleared  # this start puts the car on someone
        seen = {p.id for p in w.persons()}
        assert not seen & set(cleared) and seen == set(w.sumo.person.getIDList())
        assert not {o.id for o in w.snapshot().obstacles} & set(cleared)
    finally:
        ep.close()
