import math

import numpy as np
import pytest

from cosim.world import EgoPose, World, WorldError
from lego_protocol import geometry as geo
from sumo_scenarios.demand import ParkedVehicle, routes_xml


@pytest.fixture()
def grid_world(town_assets):
    a = town_assets("grid")
    parked = [ParkedVehicle(f"p{i}", "car", "B1B2_1", 140.0, parking_area="pa_b1b2") for i in range(3)]
    w = World(a.town, a.scene)
    w.start(routes_xml(a.netmap, [], parked), seed=1)
    w.warmup(3.0)
    w.spawn_ego("B1B2_1", 95.0, 5.0, ["B1B2", "B2B3"])
    w.step()
    yield w
    w.close()


def test_one_simulation_per_process(grid_world, town_assets):
    a = town_assets("grid")
    with pytest.raises(WorldError, match="already running"):
        World(a.town, a.scene).start(routes_xml(a.netmap, [], []), seed=0)


def test_snapshot_is_in_the_ego_frame(grid_world):
    snap = grid_world.snapshot()
    line = snap.ego_lane
    # the ego sits on its lane centre facing along it: the centre line passes (0, 0) heading +x
    s, d = geo.project(line.centre, [(0.0, 0.0)])
    assert abs(d[0]) < 0.05 and abs(np.interp(0.0, line.s_m, line.centre[:, 1])) < 0.05
    assert line.s_m[0] == pytest.approx(-50.0, abs=1.0) and line.s_m[-1] == pytest.approx(50.0, abs=1.0)
    assert not line.ends  # the grid's lanes all go on: the line stops where its window does
    assert len(snap.left_lanes) == 1 and not snap.right_lanes
    assert snap.road_left_m == pytest.approx(4.8) and snap.road_right_m == pytest.approx(-1.6)
    # parked cars: world positions map to ego-frame positions by the ego pose
    e = grid_world.ego
    by_id = {v.id: v for v in grid_world.vehicles()}
    assert snap.obstacles, "parked cars within 50 m must be listed"
    for ob in snap.obstacles:
        v = by_id[ob.id]
        loc = geo.world_to_local([(v.x_m, v.y_m)], (e.x_m, e.y_m, e.yaw_rad))[0]
        assert (ob.x_m, ob.y_m) == pytest.approx(tuple(loc), abs=1e-6)
        assert ob.parked and ob.y_m < -2.0  # in the bay to the right
    dists = [math.hypot(o.x_m, o.y_m) for o in snap.obstacles]
    assert dists == sorted(dists) and len(snap.obstacles) <= 5
    kinds = {lm.kind for lm in snap.landmarks}
    assert "parking_area" in kinds


def test_collision_with_a_parked_car_is_detected(grid_world):
    v = next(v for v in grid_world.vehicles() if v.parked)
    p = grid_world.ego_params
    # put the ego's body centre on the parked car
    grid_world.set_ego(EgoPose(v.x_m - p.centre_m * math.cos(v.yaw_rad), v.y_m - p.centre_m * math.sin(v.yaw_rad),
                               v.yaw_rad, 0.0))
    grid_world.step()
    assert v.id in grid_world.ego_collisions()


def test_offroad_is_detected_and_bays_are_not_offroad(grid_world, town_assets):
    nm = town_assets("grid").netmap
    assert not grid_world.ego_offroad()
    (x, y), h = nm.point_on_lane("B1B2_1", 60.0, -25.0)  # 25 m to the right: in the field
    grid_world.set_ego(EgoPose(x, y, h, 0.0))
    grid_world.step()
    assert grid_world.ego_offroad()
    lot, h = nm.parking_lots(nm.parking_areas["pa_b1b2"])[5]
    p = grid_world.ego_params
    grid_world.set_ego(EgoPose(lot[0] - p.centre_m * math.cos(h), lot[1] - p.centre_m * math.sin(h), h, 0.0))
    grid_world.step()
    assert not grid_world.ego_on_lane() and not grid_world.ego_offroad()


def test_a_lane_that_ends_within_the_window_says_so(town_assets):
    """The village's road out of town stops at the net's edge: 30 m before it the line ends there, and
    says it does (an agent with no route must stop); 100 m before it the line runs its full window."""
    a = town_assets("village")
    lane = "T1_V0_1"
    assert not a.netmap.successors(lane)
    w = World(a.town, a.scene)
    try:
        w.start(routes_xml(a.netmap, [], []), seed=0)
        length = a.netmap.lanes[lane].length_m
        w.spawn_ego(lane, length - 100.0, 5.0, ["T1_V0"])
        w.step()
        far = w.snapshot().ego_lane
        w.set_ego(EgoPose(*_pose_on(a.netmap, lane, length - 30.0 - w.ego_params.centre_m), 5.0))
        w.step()
        near = w.snapshot().ego_lane
    finally:
        w.close()
    assert not far.ends and far.s_m[-1] == pytest.approx(50.0, abs=1.0)
    assert near.ends and near.s_m[-1] == pytest.approx(30.0 + w.ego_params.centre_m, abs=1.0)


def _pose_on(nm, lane, pos_m):
    (x, y), h = nm.point_on_lane(lane, pos_m)
    return x, y, h


def test_traffic_due_where_the_ego_is_put_in_the_step_it_enters_is_not_put_there(town_assets):
    """A trip due to depart on the ego's edge in the very step the ego is put there departs before
    the ego is in the net to keep a gap to: at full speed, 1 m behind the car, it ran into it 0.4 s
    in. It is taken out as the spawn takes out the traffic already there; one due elsewhere departs."""
    a = town_assets("grid")
    trips = [(3.0, "car", "B1B2", "B2B3"), (3.0, "car", "D0D1", "D1D2")]
    w = World(a.town, a.scene)
    try:
        w.start(routes_xml(a.netmap, trips, []), seed=1)
        w.warmup(3.0)
        w.spawn_ego("B1B2_1", 7.7, 5.0, ["B1B2", "B2B3"])
        for _ in range(10):
            w.step()
            assert not w.ego_collisions()
        ids = {v.id for v in w.vehicles()}
        assert "t0" not in ids and "t1" in ids  # routes_xml names trips t0, t1 ... in departure order
    finally:
        w.close()


def test_the_stop_line_is_where_the_net_draws_it_on_a_lane_drawn_shorter_than_its_length():
    """Ingolstadt (in the eclipse-sumo wheel) gives a signalised approach a length of 51.4 m and
    draws it 47.2 m long. The lane position counts SUMO's length; the projection of the car on the
    shape counts the drawing's: read as one, the stop line was 4.2 m further than it was, and the
    car, stopping for red, stood over it. 8 m of shape before the line, the signal is 8 m ahead of
    the body centre, less half the car, within a centimetre."""
    from pathlib import Path

    import sumo

    from cosim.episode import TownAssets

    a = TownAssets.load(net=str(Path(sumo.SUMO_HOME) / "tools" / "game" / "fkk_in" / "ingolstadt.net.xml.gz"))
    lane = "30399663#1_2"
    ln, drawn = a.netmap.lanes[lane], float(a.netmap.lane_arc(lane)[-1])
    assert ln.length_m - drawn > 4.0 and any(lk.tl_id for lk in a.netmap.links[lane])
    w = World(a.town, a.scene)
    try:
        w.start(routes_xml(a.netmap, [], []), seed=0)
        w.spawn_ego(lane, 20.0, 0.0, [ln.edge_id])
        w.step()
        c = w.ego_params.centre_m
        (x, y), h = a.netmap.point_on_lane(lane, drawn - 8.0)  # the body centre, on the shape
        w.set_ego(EgoPose(x - c * math.cos(h), y - c * math.sin(h), h, 0.0))
        w.step()
        light, = w.snapshot().traffic_lights
        pos = w.ego_lane_pos_m
    finally:
        w.close()
    assert w.ego_lane == lane
    assert light.distance_m == pytest.approx(8.0 - w.ego_params.length_m / 2, abs=0.01)
    assert pos == pytest.approx((drawn - 8.0) * ln.length_m / drawn, abs=0.01)
