"""Infractions as the CARLA leaderboard counts them, on scripted egos that break the rules."""
import numpy as np
import pytest

from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig
from cosim.infractions import PENALTY_FACTORS, BlockedClock, Infractions, driving_score, route_completion
from lego_protocol.messages import Plan
from cosim.scene import DrivableArea
from cosim.transport import InProcTransport


class Scripted:
    """Drives a fixed shape in its own frame, whatever it sees: straight on at `speed_mps`, drifting
    sideways by `drift_mps` metres per second of plan."""

    wants_frames = False

    def __init__(self, speed_mps=9.0, drift_mps=0.0):
        self.speed, self.drift = speed_mps, drift_mps

    def __call__(self, obs):
        t = np.linspace(0.0, 6.0, 31)
        return Plan(obs.run_id, obs.step, t, self.speed * t, self.drift * t, np.full_like(t, self.speed))


def all_red(world, renderer=None, goal=None):
    for tl in world.nm.tl_junctions:
        n = len(world.sumo.trafficlight.getRedYellowGreenState(tl))
        world.sumo.trafficlight.setRedYellowGreenState(tl, "r" * n)


def test_a_scripted_ego_through_a_red_light_gets_it_counted(town_assets):
    cfg = EpisodeConfig(town="arterial", command="Turn right at the next intersection", traffic="empty", seed=0,
                        max_sim_s=20.0)
    r = run_episode(cfg, InProcTransport(Scripted()), town_assets("arterial"), on_step=all_red).to_dict()
    assert r["red_light_runs"] >= 1 and r["infractions"]["red_light_runs"] == r["red_light_runs"]
    assert r["driving_score"] <= PENALTY_FACTORS["red_light_runs"] * r["route_completion"] + 1e-9


def test_a_scripted_ego_that_leaves_the_road_gets_off_road_time(town_assets):
    cfg = EpisodeConfig(town="grid", command="Keep the lane", traffic="empty", seed=0, max_sim_s=15.0)
    r = run_episode(cfg, InProcTransport(Scripted(speed_mps=6.0, drift_mps=-2.5)), town_assets("grid")).to_dict()
    inf = r["infractions"]
    assert r["offroad"] and inf["offroad_s"] > 1.0 and 0 < inf["offroad_m"] <= inf["driven_m"]
    assert not r["success"]
    # it is scored down for the time off the road, or ends against what lines the street (a lamp post, a house)
    crashed = r["termination"] == "collision" and inf["collisions_static"] >= 1
    assert r["driving_score"] < r["route_completion"] or crashed, r
    lawful = run_episode(cfg, InProcTransport(Scripted(speed_mps=6.0)), town_assets("grid")).to_dict()
    assert lawful["infractions"]["offroad_s"] == 0.0 and lawful["infractions"]["wrong_way_s"] == 0.0


def test_no_town_puts_a_solid_object_on_the_road(town_assets):
    """Static collisions are only fair if the towns keep their kiosks, pillars and masts off the road."""
    for town in ("grid", "arterial", "highway", "suburb", "village", "downtown"):
        scene = town_assets(town).scene
        area = DrivableArea(scene, margin_m=0.0)
        names, corners, *_ = scene.obstacles()
        # every bus stop has its shelter and sign pole, every POI its building, in the collision test
        shelters = sum(lm.kind == "bus_stop" for lm in scene.landmarks)
        assert names.count("bus_shelter") == 2 * shelters, (town, names.count("bus_shelter"), shelters)
        for kind in {lm.kind for lm in scene.landmarks} & {"cafe", "food_stall", "gas_station"}:
            assert kind in names, (town, kind)
        on_road = [n for n, c in zip(names, corners) if any(area.contains(p) for p in [*c, c.mean(0)])]
        assert not on_road, (town, on_road)


def test_score_arithmetic():
    inf = Infractions(collisions_vehicle=1, red_light_runs=2, driven_m=100.0, offroad_m=10.0)
    assert inf.penalty() == pytest.approx(0.6 * 0.7 ** 2)
    assert inf.on_road_share() == pytest.approx(0.9)
    assert driving_score(inf, 0.5) == pytest.approx(0.5 * 0.9 * 0.6 * 0.49)
    assert route_completion(1, 2, 40.0, 10.0, False) == pytest.approx(0.875)
    assert route_completion(0, 1, 40.0, 80.0, False) == 0.0 and route_completion(0, 1, 5.0, 9.0, True) == 1.0
    clock = BlockedClock()
    for _ in range(300):
        clock.update((0.0, 0.0), 0.1, waiting_at_red=False)
    assert clock.idle_s == pytest.approx(29.9)
    clock.update((0.0, 0.0), 5.0, waiting_at_red=True)
    assert clock.idle_s == pytest.approx(29.9)
    assert clock.update((2.0, 0.0), 0.1, False) == 0.0
