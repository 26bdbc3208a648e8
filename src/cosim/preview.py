"""A single rendered frame of a town with traffic, for `lego-drive render`, galleries and benchmarks."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cosim.annotate import Goal
from cosim.episode import Episode, EpisodeConfig, TownAssets, seed_streams
from cosim.render import Frame
from cosim.scenario import plan_scenario
from cosim.world import World
from lego_protocol.commands import parse_atomic, step_spec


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
    """Spawn the ego as an episode would for `command` (standing, on the first start drawn), and
    draw what its camera sees. With `approach_m` the ego is first moved along its route to that
    distance before the goal."""
    cmd = parse_atomic(command)
    # 20 s of episode: the traffic is generated for the warm-up and 30 s beyond, as a preview needs
    cfg = EpisodeConfig(town=assets.town.name, command=command, steps=(step_spec(cmd),), traffic=traffic,
                        weather=weather, seed=seed, width_px=width_px, height_px=height_px, warmup_s=warmup_s,
                        max_sim_s=20.0)
    scen = plan_scenario(assets.scene, cmd, seed_streams(seed)["scenario"])
    ep = Episode.start(cfg, assets, [cmd], scenario=replace(scen, spawn_speed_mps=0.0))
    try:
        world, goal = ep.world, ep.goal
        if approach_m is not None:
            _move_before_goal(world, goal, approach_m)
        world.step()
        e = world.ego
        pose = (e.x_m, e.y_m, e.yaw_rad)
        vehicles = list(world.road_users())  # the people walking too
        frame = ep.renderer.render(pose, vehicles, world.tl_states(), frame_index=world.step_index)
        return Preview(frame, ep.renderer.goal_mask(pose, goal.region), goal, pose, vehicles)
    finally:
        ep.close()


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
