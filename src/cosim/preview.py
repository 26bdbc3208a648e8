"""A single rendered frame of a town with traffic, for `lego-drive render`, galleries and benchmarks."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.annotate import Goal
from lego_protocol.camera import CameraModel
from lego_protocol.commands import parse_atomic
from cosim.episode import TownAssets, _ground_with_room, tl_states, seed_streams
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
            approach_m: float | None = None) -> Preview:
    """Spawn the ego as an episode would for `command`, and draw what its camera sees.

    With `approach_m` the ego is first moved along its route to that distance before the goal.
    """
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
        world.route = goal.route
        if approach_m is not None:
            _move_before_goal(world, goal, approach_m)
        world.step()
        e = world.ego
        pose = (e.x_m, e.y_m, e.yaw_rad)
        renderer = Renderer(assets.scene, CameraModel.front(width_px, height_px), weather,
                            seed=int(rng["render"].integers(2**31 - 1)))
        vehicles = list(world.vehicles())
        frame = renderer.render(pose, vehicles, tl_states(world), frame_index=world.step_index)
        return Preview(frame, renderer.goal_mask(pose, goal.region), goal, pose, vehicles)
    finally:
        world.close()


def _move_before_goal(world: World, goal: Goal, approach_m: float) -> None:
    from cosim.route import path_polyline, pieces_ahead
    from cosim.world import EgoPose
    from lego_protocol import geometry as geo

    pieces = pieces_ahead(world.nm, world.ego_lane, world.ego_lane_pos_m, world.route, 200.0)
    path = path_polyline(world.nm, pieces)
    s_goal, _ = geo.project(path, [goal.point])
    pts, heading = geo.interpolate(path, [max(float(s_goal[0]) - approach_m, 0.0)])
    h, c = float(heading[0]), world.ego_params.centre_m  # the body centre goes on the path
    world.set_ego(EgoPose(float(pts[0, 0]) - c * np.cos(h), float(pts[0, 1]) - c * np.sin(h), h, 0.0))
