"""The living street's look: buildings, trees, lamp posts and kerbs along the streets, lit signal
lamps, brake and tail lights, a wet road; and the cyclists riding in the traffic."""
import dataclasses
import math

import numpy as np
import pytest

from cosim import labels as L
from cosim.boxes import StaticBoxes
from cosim.episode import Episode, EpisodeConfig, plan_to_world, seed_streams
from cosim.infractions import PENALTY_FACTORS
from cosim.looks import get_look
from cosim.render import Renderer
from cosim.solids import person_boxes, vehicle_boxes
from cosim.streetscape import streetscape
from cosim.world import EgoPose, VehicleState
from lego_protocol.camera import CameraModel
from lego_protocol.commands import parse_steps
from lego_protocol.messages import Plan
from sumo_scenarios.demand import CYCLIST_SHARE, DENSITIES_VEH_PER_LANE_KM, cyclist_trips, traffic_trips


def _labels(groups):
    return [g[0].label for g in groups]


def test_urban_streets_are_lined_and_the_motorway_is_not(town_assets):
    down = _labels(town_assets("downtown").scene.street().solids)
    for label in (L.BUILDING, L.TREE, L.POLE):
        assert down.count(label) >= 20, (L.NAMES[label], down.count(label))
    assert town_assets("highway").scene.street().solids == []
    assert len(town_assets("downtown").scene.street().kerbs) >= 20


def test_the_same_net_gives_the_same_street(town_assets):
    scene = town_assets("suburb").scene
    a, b = streetscape(scene, "suburb"), streetscape(scene, "suburb")
    assert [(g[0].label, tuple(g[0].centre), g[0].height) for g in a.solids] == \
           [(g[0].label, tuple(g[0].centre), g[0].height) for g in b.solids]
    assert streetscape(scene, "village").solids != a.solids  # the style matters


def test_a_street_frame_labels_buildings_trees_lamp_posts_and_kerbs(town_assets):
    a = town_assets("downtown")
    (x, y), h = a.netmap.point_on_lane("J00_J01_1", 20.0)
    r = Renderer(a.scene, CameraModel.front(640, 480), "day", cache=a.render_cache)
    lab = r.render((x, y, h)).labels
    counts = {L.NAMES[i]: int((lab == i).sum()) for i in (L.BUILDING, L.TREE, L.POLE, L.KERB)}
    assert all(n > 30 for n in counts.values()), counts


def test_an_osm_import_s_buildings_are_extruded_from_their_outlines(town_assets):
    scene = town_assets("grid").scene
    (x, y), h = scene.netmap.point_on_lane("B1B2_1", 100.0, -30.0)  # a block's middle, 30 m off the road
    outline = np.array([[x - 6, y - 4], [x + 6, y - 4], [x + 6, y + 4], [x - 6, y + 4]])
    on_road = outline + np.array(scene.netmap.point_on_lane("B1B2_1", 100.0)[0]) - [x, y]
    st = streetscape(scene, "city", [outline, on_road])
    houses = [g for g in st.solids if g[0].label == L.BUILDING]
    assert len(houses) == 1 and np.allclose(houses[0][0].centre, [x, y], atol=0.01)
    assert sorted([houses[0][0].length, houses[0][0].width]) == pytest.approx([8.0, 12.0])


def _car(speed, accel, parked=False, cls="car"):
    return VehicleState("v", cls, 10.0, 0.0, 0.0, speed, 4.5, 1.8, 1.5, parked, accel_mps2=accel)


def test_brake_lights_while_braking_or_standing_tail_lights_with_the_lamps_on():
    lit = lambda boxes: [b for b in boxes if b.glow == "on"]  # noqa: E731
    assert lit(vehicle_boxes(_car(10.0, 0.0), 0, lamps=False)) == []
    braking = lit(vehicle_boxes(_car(8.0, -2.0), 0, lamps=False))
    standing = lit(vehicle_boxes(_car(0.0, 0.0), 0, lamps=False))
    assert len(braking) == len(standing) == 2 and all(b.centre[0] < 10.0 for b in braking)  # at the rear
    assert lit(vehicle_boxes(_car(0.0, 0.0, parked=True), 0, lamps=False)) == []
    night = lit(vehicle_boxes(_car(10.0, 0.0), 0, lamps=True))
    assert len(night) == 4 and {b.colour for b in night if b.centre[0] < 10.0} != {b.colour for b in braking}


def test_a_ridden_bike_has_a_rider_a_parked_one_none_and_walkers_stride():
    ridden = vehicle_boxes(dataclasses.replace(_car(4.0, 0.0, cls="bike"), length_m=1.8, width_m=0.65), 3, False)
    parked = vehicle_boxes(dataclasses.replace(_car(0.0, 0.0, True, cls="bike"), length_m=1.8, width_m=0.65), 3, False)
    assert any(b.label == L.RIDER for b in ridden) and not any(b.label == L.RIDER for b in parked)
    walker = VehicleState("p", "pedestrian", 0.0, 0.0, 0.0, 1.3, 0.5, 0.6, 1.75, False)
    legs = lambda p: sorted(round(b.centre[0], 3) for b in person_boxes(p, 0)[:2])  # noqa: E731
    a, b = legs(walker), legs(dataclasses.replace(walker, x_m=0.35))  # a quarter stride on
    assert a != [b_ - 0.35 for b_ in b]  # the legs moved against each other, not only with the body
    still = dataclasses.replace(walker, speed_mps=0.0)
    assert legs(still)[0] == legs(still)[1]  # standing: feet together


def test_a_signal_lights_the_lamp_it_shows(town_assets):
    st = StaticBoxes.of(town_assets("downtown").scene.solids())
    (i, tl, colour), *_ = st.signals
    assert not st.unlit({tl: colour})[i] and st.unlit({tl: "r" if colour != "r" else "g"})[i]
    lamps_of_head = [c for j, t, c in st.signals if t == tl]
    assert sorted(lamps_of_head) == ["g", "r", "y"]


def test_a_wet_road_is_darker(town_assets):
    a = town_assets("grid")
    (x, y), h = a.netmap.point_on_lane("A1A2_1", 40.0)
    rain = dataclasses.replace(get_look("rain"), rain=False)  # no streaks: the road alone
    cam = CameraModel.front(320, 240)
    wet = Renderer(a.scene, cam, rain, cache=a.render_cache).render((x, y, h))
    dry = Renderer(a.scene, cam, dataclasses.replace(rain, wet=0.0), cache=a.render_cache).render((x, y, h)).image
    road = wet.labels == L.ROAD
    assert road.sum() > 1000 and wet.image[road].mean() < dry[road].mean() - 5


def test_cyclists_are_a_seeded_share_of_the_traffic(town_assets):
    nm = town_assets("downtown").netmap
    assert cyclist_trips(nm, "empty", seed_streams(0)["cyclists"], 300.0) == []
    a = cyclist_trips(nm, "dense", seed_streams(3)["cyclists"], 300.0)
    assert a == cyclist_trips(nm, "dense", seed_streams(3)["cyclists"], 300.0) and a
    assert all(vt == "bike" and f != t for _, vt, f, t in a)
    cars = traffic_trips(nm, "dense", seed_streams(3)["demand"], 300.0)
    assert 0.3 * CYCLIST_SHARE < len(a) / len(cars) < 3 * CYCLIST_SHARE, (len(a), len(cars))
    assert DENSITIES_VEH_PER_LANE_KM["empty"] == 0


@pytest.mark.sim
def test_cyclists_ride_where_the_town_has_them_and_hitting_one_is_counted(town_assets):
    cfg = EpisodeConfig(town="downtown", command="Keep the lane", traffic="dense", seed=2)
    ep = Episode.start(cfg, town_assets("downtown"), parse_steps(cfg.command))
    try:
        w = ep.world
        riders = [v for v in w.vehicles() if v.cls == "bike" and not v.parked]
        assert riders
        bike = min(riders, key=lambda v: math.hypot(v.x_m - w.ego.x_m, v.y_m - w.ego.y_m))
        c = w.ego_params.centre_m  # the ego's body onto the bike, at 3 m/s
        w.set_ego(EgoPose(bike.x_m - c * math.cos(bike.yaw_rad), bike.y_m - c * math.sin(bike.yaw_rad),
                          bike.yaw_rad, 3.0))
        t = np.linspace(0.0, 6.0, 13)
        out = ep.step(plan_to_world(Plan("t", 0, t, 3.0 * t, np.zeros_like(t), np.full_like(t, 3.0)), w.ego,
                                    w.sim_time_s, False))
        assert out.termination == "collision" and ep.infractions.collisions_cyclist >= 1
        assert ep.infractions.collisions_vehicle == 0
        assert ep.infractions.penalty() == pytest.approx(PENALTY_FACTORS["collisions_cyclist"] **
                                                         ep.infractions.collisions_cyclist)
    finally:
        ep.close()
    off = EpisodeConfig(town="downtown", command="Keep the lane", traffic="dense", seed=2, cyclists=False)
    ep = Episode.start(off, town_assets("downtown"), parse_steps(off.command))
    try:
        assert not [v for v in ep.world.vehicles() if v.cls == "bike" and not v.parked]
    finally:
        ep.close()
