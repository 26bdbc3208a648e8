"""One episode's world: its configuration, the town it runs in, and `Episode`, a started world
that the closed loop (`cosim.closed_loop`), the Gymnasium env and the preview step.

Seeds: one episode seed is split with numpy's SeedSequence into independent streams, in
this order: scenario (spawn, parked vehicles), demand (traffic), sumo (SUMO's --seed),
render (rain streaks), pedestrians (who walks where). Adding a stream at the end never changes
the others' draws.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from cosim.annotate import EgoOnMap, Goal, ground
from cosim.checks import default_checks
from cosim.controller import TrackingController, WorldPlan, bicycle_step
from cosim.infractions import Infractions
from cosim.judge import DONE, REACHED_OFFROAD, StepJudge
from cosim.render import Frame, RenderCache, Renderer
from cosim.result import JUDGED_AGAINST
from cosim.scenario import ScenarioPlan, plan_steps
from cosim.scene import StaticScene, build_scene
from cosim.trace import EpisodeTrace
from cosim.turns import next_turn
from cosim.world import STEP_S, EgoPose, World
from lego_protocol import geometry as geo
from lego_protocol.camera import CameraModel
from lego_protocol.commands import AtomicCommand, CommandError, parse_step_spec, parse_steps, step_spec
from lego_protocol.messages import GoalHint, Observation, Plan
from lego_protocol.snapshot import Snapshot
from lego_protocol.tracks import TRACKS, observe
from sumo_scenarios.demand import cyclist_trips, has_bike_lanes, pedestrian_walks, routes_xml, traffic_trips
from sumo_scenarios.netmap import NetMap, load_netmap
from sumo_scenarios.osm_import import building_outlines
from sumo_scenarios.towns import Town, resolve_town

SEED_STREAMS = ("scenario", "demand", "sumo", "render", "pedestrians", "cyclists")


@dataclass
class EpisodeConfig:
    town: str = "grid"
    net: str | None = None
    additional: tuple[str, ...] = ()
    net_name: str = ""  # what results call the net (default: its file name)
    command: str = "Stop at the bus stop"
    # the steps the command means, `kind[:target[:side]]` each: what success is judged against.
    # Empty: the command's own steps, if each is a phrasing `lego_protocol.commands` knows.
    steps: tuple[str, ...] = ()
    # where `steps` came from: "scenario" (given, or the command's own phrasings) or
    # "agent_understanding" (free text only the agent's language understanding could read)
    judged_against: str = "scenario"
    # what the agent may read (lego_protocol.tracks): "sensors", "map" or "privileged"; "" = the agent's own
    track: str = ""
    traffic: str = "light"
    # people walking at the traffic's level on a net with sidewalks (sumo_scenarios.demand); False:
    # nobody walks (a benchmark's reference without them)
    pedestrians: bool = True
    # cyclists riding in the traffic, on a town that has them (TownAssets.cyclists); False: none
    cyclists: bool = True
    weather: str = "day"
    seed: int = 0
    width_px: int = 640
    height_px: int = 480
    replan_every_s: float = 0.5
    # a plan takes effect this long after its observation; meanwhile the world steps on under the
    # previous plan (0: the simulator waits for every plan before the next step)
    plan_latency_s: float = 0.5
    max_sim_s: float = 60.0
    warmup_s: float = 20.0
    agent_timeout_s: float = 5.0
    image_encoding: str = "jpeg"
    jpeg_quality: int = 90
    goal_hint: bool = True  # False: the agent gets no goal hint and is not told which step is under way
    run_id: str = "episode"
    strip_frames: int = 6
    strip_every_s: float = 2.0  # how often a frame is kept for the strip when the agent reads none

    def validate(self) -> "EpisodeConfig":
        """Raise ConfigError naming the first field out of range (before anything starts)."""
        from cosim.looks import LOOK_NAMES
        from lego_protocol.keys import TransportError, check_run_id
        from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM

        def need(ok: bool, name: str, expected: str) -> None:
            if not ok:
                raise ConfigError(f"{name} = {getattr(self, name)!r}: expected {expected}")

        try:
            check_run_id(self.run_id)
        except TransportError as e:
            raise ConfigError(f"run_id: {e}") from None
        for name in ("max_sim_s", "agent_timeout_s", "replan_every_s"):
            v = getattr(self, name)
            need(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, "a number of seconds > 0")
        need(math.isfinite(self.plan_latency_s) and self.plan_latency_s >= 0, "plan_latency_s", "seconds >= 0")
        need(math.isfinite(self.warmup_s) and self.warmup_s >= 0, "warmup_s", "seconds >= 0")
        need(isinstance(self.seed, int) and 0 <= self.seed < 2**63, "seed", "an integer >= 0")
        need(16 <= self.width_px <= 8192 and 16 <= self.height_px <= 8192, "width_px", "16..8192 pixels (and height)")
        need(self.traffic in DENSITIES_VEH_PER_LANE_KM, "traffic", f"one of {', '.join(DENSITIES_VEH_PER_LANE_KM)}")
        need(self.weather in LOOK_NAMES, "weather", f"one of {', '.join(LOOK_NAMES)}")
        need(self.image_encoding in ("jpeg", "raw"), "image_encoding", "jpeg or raw")
        need(1 <= self.jpeg_quality <= 100, "jpeg_quality", "1..100")
        need(bool(self.command.strip()), "command", "some text")
        need(self.track in ("", *TRACKS), "track", f"one of {', '.join(TRACKS)}")
        need(self.judged_against in JUDGED_AGAINST, "judged_against", f"one of {', '.join(JUDGED_AGAINST)}")
        return self


class ConfigError(ValueError):
    pass


@dataclass
class TownAssets:
    """What an episode needs of a town, loaded once and reusable across episodes."""

    town: Town
    netmap: NetMap
    scene: StaticScene
    render_cache: RenderCache | None = None  # the renderers' shared geometry and backgrounds

    def __post_init__(self):
        if self.render_cache is None:
            self.render_cache = RenderCache(self.scene)

    @property
    def cyclists(self) -> bool:
        """Do cyclists ride here: as the town says, or (a user's net) where the net has bike lanes."""
        return self.town.cyclists if self.town.cyclists is not None else has_bike_lanes(self.netmap)

    @staticmethod
    def load(name: str | None = None, net: str | None = None, additional=()) -> "TownAssets":
        town = resolve_town(name, net, tuple(additional))
        nm = load_netmap(town)
        outlines = building_outlines(town.building_file) if town.building_file else ()
        return TownAssets(town, nm, build_scene(nm, town.style, outlines))


def seed_streams(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(seed).spawn(len(SEED_STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(SEED_STREAMS, children)}


def episode_steps(cfg: EpisodeConfig) -> list[AtomicCommand]:
    """The steps success is judged against: `cfg.steps`, or those of the command's own phrasings."""
    if cfg.steps:
        return [parse_step_spec(s) for s in cfg.steps]
    return parse_steps(cfg.command)


def _encode_image(img: np.ndarray, encoding: str, quality: int) -> bytes:
    if encoding == "raw":
        return np.ascontiguousarray(img).tobytes()
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def plan_to_world(plan: Plan, pose: EgoPose, t0: float, stops: bool) -> WorldPlan:
    xy = geo.local_to_world(np.column_stack([plan.x_m, plan.y_m]), (pose.x_m, pose.y_m, pose.yaw_rad))
    return WorldPlan(t0 + plan.t_s, xy, plan.speed_mps.astype(float), stops)


def goal_hint(goal: Goal, pose: tuple[float, float, float]) -> GoalHint:
    """The true goal in the ego frame at `pose` (x, y, yaw), for agents that read it."""
    gl = geo.world_to_local([goal.point], pose)[0]
    return GoalHint(float(gl[0]), float(gl[1]), float(geo.wrap_angle(goal.heading_rad - pose[2])),
                    goal.mode, goal.speed_limit_mps, geo.world_to_local(goal.region, pose))


def observation(cfg: EpisodeConfig, world: World, goal: Goal, camera, snap: Snapshot, image: np.ndarray | None,
                track: str) -> Observation:
    """What the agent is sent now: `snap` as `track` shows it, the frame `image` (None: the agent
    reads none), and the goal hint and the route's next turn only if `cfg.goal_hint`."""
    e = world.ego
    hint = goal_hint(goal, (e.x_m, e.y_m, e.yaw_rad)) if cfg.goal_hint else None
    if image is not None:
        encoding, data = cfg.image_encoding, _encode_image(image, cfg.image_encoding, cfg.jpeg_quality)
    else:
        encoding, data = "none", b""
    # an agent that chooses its own way (Plan.turn) is not told the route's: it would give the turn away
    turn = next_turn(world.nm, world.ego_lane, world.ego_lane_pos_m, world.route) if cfg.goal_hint else ""
    return Observation(cfg.run_id, world.step_index, round(world.sim_time_s, 6), cfg.command,
                       step_spec(goal.command) if cfg.goal_hint else "", camera, encoding, data,
                       observe(replace(snap, next_turn=turn), track), hint, track)


def ground_with_room(cmd: AtomicCommand, scene: StaticScene, world: World) -> Goal:
    """Ground `cmd` from where the ego is now; the scenario frees the space behind a "park behind" target."""
    ego = EgoOnMap(world.ego_lane, world.ego_lane_pos_m, world.route,
                   world.ego_params.length_m, world.ego_params.width_m)
    goal = ground(cmd, scene, ego, world.vehicles(), allow_blocked=True)
    for vid in goal.blocking:
        world.remove_vehicle(vid)
    return goal


def ego_controller(world: World) -> TrackingController:
    """The default controller, with the ego's own limits."""
    p = world.ego_params
    return TrackingController(p.wheelbase_m, p.max_steer_rad, p.max_steer_rate_radps, p.max_accel_mps2,
                              p.max_decel_mps2)


@dataclass
class StepOutcome:
    """What one simulation step of an `Episode` did."""

    events: list[tuple[str, str]]  # (event kind, detail), in the order they happened
    infractions: dict[str, float]  # added to the episode's Infractions this step
    termination: str = ""  # "" while the episode goes on
    verdict: str = ""  # the judge's: cosim.judge.DONE, REACHED_OFFROAD or "" (pending)


def episode_demand(cfg: EpisodeConfig, assets: TownAssets, rng: dict) -> tuple[list, list]:
    """(vehicle and cyclist trips, people's walks) of an episode, from its seed streams (`seed_streams`)."""
    horizon_s = cfg.warmup_s + cfg.max_sim_s + 10.0
    trips = traffic_trips(assets.netmap, cfg.traffic, rng["demand"], horizon_s)
    if cfg.cyclists and assets.cyclists:
        trips = trips + cyclist_trips(assets.netmap, cfg.traffic, rng["cyclists"], horizon_s)
    walks = pedestrian_walks(assets.netmap, cfg.traffic, rng["pedestrians"], horizon_s) if cfg.pedestrians else []
    return trips, walks


class Episode:
    """A started episode: the world with the ego spawned, the current goal and its judge, the
    per-step checks (`cosim.checks`), the infractions and the trace.

    `Episode.start` seeds and starts it; `step(plan)` drives one simulation step and judges it.
    The closed loop, the Gymnasium env and the preview all start and step episodes this way.
    """

    def __init__(self, cfg: EpisodeConfig, assets: TownAssets, steps: list[AtomicCommand], world: World,
                 goal: Goal, scenario: ScenarioPlan, checks: list | None = None):
        self.cfg, self.assets, self.steps, self.world, self.goal = cfg, assets, steps, world, goal
        self.spawn_lane, self.spawn_pos_m = scenario.spawn_lane, scenario.spawn_pos_m
        rng_render = seed_streams(cfg.seed)["render"]
        self.camera = CameraModel.front(cfg.width_px, cfg.height_px)
        self.renderer = Renderer(assets.scene, self.camera, cfg.weather, seed=int(rng_render.integers(2**31 - 1)),
                                 cache=assets.render_cache)
        self.ctrl = ego_controller(world)
        self.checks = default_checks(world) if checks is None else checks
        self.infractions = Infractions()
        self.judge = StepJudge(goal, world.nm)
        self.trace = EpisodeTrace()
        self.goals = [goal]
        self.step_index = 0  # of the command's steps: the one under way
        self.steps_completed = 0
        self.final_goal_distance_m: float | None = None
        self.passed_on_target_lane: bool | None = None
        self.speed_near_goal_mps: float | None = None
        self.error = ""
        self.start_distance_m = float(np.hypot(*(world.ego_centre() - goal.point)))
        self.t_start_s = world.sim_time_s

    @staticmethod
    def start(cfg: EpisodeConfig, assets: TownAssets, steps: list[AtomicCommand], workdir: Path | None = None,
              scenario: ScenarioPlan | None = None) -> "Episode":
        """Seeded scenario (or the given one), traffic, warm-up, spawn and the first goal. The caller
        closes the episode; the world is closed here if starting fails."""
        rng = seed_streams(cfg.seed)
        scen = scenario or plan_steps(assets.scene, steps, rng["scenario"])
        trips, walks = episode_demand(cfg, assets, rng)
        world = World(assets.town, assets.scene, workdir=workdir)
        try:
            world.start(routes_xml(assets.netmap, trips, scen.parked, walks), int(rng["sumo"].integers(2**31 - 1)))
            world.warmup(cfg.warmup_s)
            world.spawn_ego(scen.spawn_lane, scen.spawn_pos_m, scen.spawn_speed_mps, scen.route)
            goal = ground_with_room(steps[0], assets.scene, world)
        except BaseException:
            world.close()
            raise
        if cfg.goal_hint:  # an agent without the hint chooses its own way at junctions (Plan.turn)
            world.route = goal.route
        return Episode(cfg, assets, steps, world, goal, scen)

    def close(self) -> None:
        try:
            self.trace.vehicles = list(self.world.road_users())  # where the traffic was at the end, for the top-down
        except Exception:
            pass
        self.world.close()

    @property
    def offroad(self) -> bool:
        """Whether the ego has left the road at any time so far."""
        return any(getattr(c, "ever", False) for c in self.checks)

    @property
    def collided_with(self) -> list[str]:
        return next((c.hits for c in self.checks if getattr(c, "hits", None)), [])

    def render(self, with_labels: bool = False) -> Frame:
        """The front camera now."""
        w, e = self.world, self.world.ego
        return self.renderer.render((e.x_m, e.y_m, e.yaw_rad), w.road_users(), w.tl_states(),
                                    frame_index=w.step_index, with_labels=with_labels)

    def observe(self, snap: Snapshot, image: np.ndarray | None, track: str) -> Observation:
        return observation(self.cfg, self.world, self.goal, self.camera, snap, image, track)

    def step(self, plan: WorldPlan | None, on_step=None) -> StepOutcome:
        """Track `plan` for one simulation step on the kinematic bicycle, step the world, then run
        the checks in order and, if none ended the episode, judge the current step.
        `on_step(world, renderer, goal)` is called between the two (recorders read the world there)."""
        w, e, p = self.world, self.world.ego, self.world.ego_params
        a, steer = self.ctrl.command(e.x_m, e.y_m, e.yaw_rad, e.speed_mps, e.steer_rad, plan, w.sim_time_s, STEP_S)
        x, y, yaw, v = bicycle_step(e.x_m, e.y_m, e.yaw_rad, e.speed_mps, a, steer, p.wheelbase_m, STEP_S,
                                    p.max_speed_mps)
        w.set_ego(EgoPose(x, y, yaw, v, (v - e.speed_mps) / STEP_S, steer))
        w.step()
        c = w.ego_centre()
        tr = self.trace
        moved = float(np.hypot(*(c - tr.xy[-1]))) if tr.xy else 0.0
        tr.t_s.append(w.sim_time_s)
        tr.xy.append(c)
        tr.yaw.append(yaw)
        tr.speed.append(v)
        if on_step is not None:
            on_step(w, self.renderer, self.goal)
        out = StepOutcome([], {"driven_m": moved})
        self.infractions.driven_m += moved
        for check in self.checks:
            o = check.update(w, moved)
            out.events += o.events
            for k, dv in o.infractions.items():
                setattr(self.infractions, k, getattr(self.infractions, k) + dv)
                out.infractions[k] = out.infractions.get(k, 0) + dv
            if o.termination:
                out.termination = o.termination
                return out
        self._judge(c, v, out)
        return out

    def _judge(self, c: np.ndarray, v: float, out: StepOutcome) -> None:
        was_passed = self.judge.passed
        out.verdict = self.judge.update(c, v, self.world.ego_lane, self.offroad)
        self.final_goal_distance_m = self.judge.distance_m
        if self.judge.passed and not was_passed:
            self.passed_on_target_lane = self.judge.passed_on_target_lane
            if self.goal.mode == "slow":
                self.speed_near_goal_mps = round(self.judge.speed_near_goal_mps, 3)
        if out.verdict == REACHED_OFFROAD:
            out.termination = "goal_reached"  # reached, but not without leaving the road
        elif out.verdict == DONE:
            self.steps_completed += 1
            self.step_index += 1
            if self.step_index >= len(self.steps):
                out.termination = "goal_reached"
            else:
                out.events.append(("step_done", step_spec(self.goal.command)))
                self._next_goal(c, out)

    def _next_goal(self, c: np.ndarray, out: StepOutcome) -> None:
        nxt = self.steps[self.step_index]
        try:
            self.goal = ground_with_room(nxt, self.assets.scene, self.world)
        except CommandError as err:
            out.termination = "step_ungroundable"
            self.error = f"step {self.step_index + 1} ({step_spec(nxt)}): {err}"
            return
        if self.cfg.goal_hint:
            self.world.route = self.goal.route
        self.goals.append(self.goal)
        self.judge = StepJudge(self.goal, self.world.nm)
        self.final_goal_distance_m = self.start_distance_m = float(np.hypot(*(c - self.goal.point)))

    @property
    def success(self) -> bool:
        return self.step_index >= len(self.steps)
