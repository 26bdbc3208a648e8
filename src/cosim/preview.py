"""A single rendered frame of a town with traffic, for `lego-drive render`, galleries and benchmarks."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.annotate import Goal
from cosim.camera import CameraModel
from cosim.commands import parse_atomic
from cosim.episode import TownAssets, _ground_with_room, _tl_states, seed_streams
from cosim.render import Frame, Renderer
from cosim.scenario import plan_scenario
from cosim.world import World
from sumo_scenarios.demand import routes_xml, traffic_trips


@dataclass
class Preview:
    frame: Frame
    goal_mask: np.ndarray
    goal: Goal
    pose: tuple
    vehicles: list


def preview(assets: TownAssets, command: str = "Keep the lane", traffic: str = "light", weather: str = "day",
            seed: int = 0, width_px: int = 640, height_px: int = 480, warmup_s: float = 20.0,
            drive_s: float = 0.0) -> Preview:
    """Spawn the ego as an episode would for `command`, and draw what its camera sees."""
    cmd = parse_atomic(command)
    rng = seed_streams(seed)
    scen = plan_scenario(assets.scene, cmd, rng["scenario"])
    trips = traffic_trips(assets.netmap, traffic, rng["demand"], warmup_s + 30.0)
    world = World(assets.town, assets.scene)
    try:
        world.start(routes_xml(assets.netmap, trips, scen.parked), int(rng["sumo"].integers(2**31 - 1)))
        world.warmup(warmup_s)
        world.spawn_ego(scen.spawn_lane, scen.spawn_pos_m, 0.0, scen.route)
        goal = _ground_with_room(cmd, assets.scene, world)
        world.step()
        e = world.ego
        pose = (e.x_m, e.y_m, e.yaw_rad)
        renderer = Renderer(assets.scene, CameraModel.front(width_px, height_px), weather,
                            seed=int(rng["render"].integers(2**31 - 1)))
        vehicles = list(world.vehicles())
        frame = renderer.render(pose, vehicles, _tl_states(world), frame_index=world.step_index)
        return Preview(frame, renderer.goal_mask(pose, goal.region), goal, pose, vehicles)
    finally:
        world.close()
