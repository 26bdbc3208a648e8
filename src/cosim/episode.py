"""One closed-loop episode: world, renderer, a transport to the agent, controller, checks, result.

Seeds: one episode seed is split with numpy's SeedSequence into independent streams, in
this order: scenario (spawn, parked vehicles), demand (traffic), sumo (SUMO's --seed),
render (rain streaks). Adding a stream at the end never changes the others' draws.
"""
from __future__ import annotations

import json
import math
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from cosim.annotate import EgoOnMap, Goal, ground
from cosim.controller import TrackingController, WorldPlan, bicycle_step
from cosim.infractions import BLOCKED_AFTER_S, BlockedClock, Infractions, driving_score, route_completion
from cosim.judge import DONE, REACHED_OFFROAD, StepJudge
from cosim.render import RenderCache, Renderer
from cosim.route import route_with_turn
from cosim.scenario import plan_steps
from cosim.scene import StaticScene, build_scene
from cosim.transport import SimTransport
from cosim.turns import next_turn
from cosim.world import STEP_S, EgoPose, World
from lego_protocol import geometry as geo
from lego_protocol.camera import CameraModel
from lego_protocol.commands import PAPER_TYPE, AtomicCommand, CommandError, parse_step_spec, parse_steps, step_spec
from lego_protocol.messages import TURNS, EpisodeEvent, GoalHint, Observation, Plan
from lego_protocol.snapshot import Snapshot
from lego_protocol.tracks import TRACKS, observe
from sumo_scenarios.demand import routes_xml, traffic_trips
from sumo_scenarios.netmap import NetMap, load_netmap
from sumo_scenarios.towns import Town, resolve_town

SEED_STREAMS = ("scenario", "demand", "sumo", "render")
# result fields that measure the machine, not the episode: excluded when results are compared
TIMING_KEYS = ("wall_seconds", "loop_wall_seconds", "mean_plan_ms", "plan_ms_p50", "plan_ms_p99")
# "blocked": no progress for infractions.BLOCKED_AFTER_S; "crash": the suite's worker or agent died
JUDGED_AGAINST = ("scenario", "agent_understanding")
TERMINATIONS = ("goal_reached", "timeout", "collision", "blocked", "agent_timeout", "refused", "step_ungroundable",
                "error", "crash")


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


class _Ungroundable(Exception):
    """The scenario cannot ground the first step here (ends the episode as step_ungroundable)."""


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

    @staticmethod
    def load(name: str | None = None, net: str | None = None, additional=()) -> "TownAssets":
        town = resolve_town(name, net, tuple(additional))
        nm = load_netmap(town)
        return TownAssets(town, nm, build_scene(nm))


def seed_streams(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(seed).spawn(len(SEED_STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(SEED_STREAMS, children)}


@dataclass
class EpisodeTrace:
    """Per-step record kept for metrics and pictures (not written to result.json)."""

    t_s: list = field(default_factory=list)
    xy: list = field(default_factory=list)  # body centre
    yaw: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    accel: list = field(default_factory=list)
    frames: list = field(default_factory=list)  # (step, image, ego pose): masks are drawn when needed
    plans: list = field(default_factory=list)  # world xy of each plan
    predicted: dict = field(default_factory=dict)  # observation step -> (goal mask PNG, goal x, y in its ego frame)
    vehicles: list = field(default_factory=list)  # the other vehicles at the end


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


def _metrics(trace: EpisodeTrace, goal: Goal | None = None) -> dict:
    """Comfort metrics of the driven trajectory.

    `smoothness_mps2` is our reading of the paper's smoothness ("how gradually the trajectory
    approaches the goal"): the RMS of the second time derivative of the distance to the goal.
    """
    v = np.asarray(trace.speed)
    if len(v) < 4:
        return {"mean_abs_jerk_mps3": 0.0, "mean_abs_accel_mps2": 0.0, "mean_speed_mps": 0.0,
                "smoothness_mps2": 0.0}
    a = np.diff(v) / STEP_S
    jerk = np.diff(a) / STEP_S
    yaw = np.unwrap(np.asarray(trace.yaw))
    lat = v[1:] * np.diff(yaw) / STEP_S
    out = {"mean_abs_jerk_mps3": float(np.mean(np.abs(jerk))), "mean_abs_accel_mps2": float(np.mean(np.abs(a))),
           "mean_abs_lat_accel_mps2": float(np.mean(np.abs(lat))), "mean_speed_mps": float(np.mean(v)),
           "smoothness_mps2": 0.0}
    if goal is not None:
        dist = np.hypot(*(np.asarray(trace.xy) - goal.point).T)
        out["smoothness_mps2"] = float(np.sqrt(np.mean((np.diff(dist, 2) / STEP_S**2) ** 2)))
    return out


def run_episode(cfg: EpisodeConfig, transport: SimTransport, assets: TownAssets | None = None,
                out_dir: Path | None = None, on_observation=None, agent_name: str = "",
                transport_name: str = "", on_step=None, pictures: str = "all", video: bool = False) -> dict:
    """Run one episode and return its result (also written to `out_dir`/result.json).

    `on_step(world, renderer, goal)`, if given, is called after every simulation step: the
    dataset recorder and live monitors read the world there (the agent never sees it).
    `pictures`: "all" writes result, config and pictures to `out_dir`; "failed" only for an
    episode that did not succeed (a suite's choice); "none" only result.json and config.json.
    `video`: also `out_dir`/episode.mp4 (cosim.video), one frame per simulation step.
    """
    wall0 = time.perf_counter()
    place = cfg.town if cfg.net is None else (cfg.net_name or Path(cfg.net).name)
    result: dict = {"town": place, "command": cfg.command,
                    "traffic": cfg.traffic, "weather": cfg.weather, "seed": cfg.seed, "agent": agent_name,
                    "transport": transport_name, "success": False, "success_2m": False,
                    "final_goal_distance_m": None, "collisions": 0, "offroad": False, "termination": "error",
                    "sim_seconds": 0.0, "wall_seconds": 0.0, "error": "",
                    "track": cfg.track or "privileged", "goal_hint": cfg.goal_hint, "judged_against": cfg.judged_against}
    trace = EpisodeTrace()
    world = None
    goal = None
    renderer = None
    vid = None
    try:
        steps = episode_steps(cfg)
        cmd = steps[0]
        composite = len(steps) > 1 or (cmd.kind == "keep_lane" and bool(cmd.target))
        result.update(command_kind=cmd.kind, paper_type="III" if composite else PAPER_TYPE[cmd.kind], mode=cmd.mode,
                      steps=[step_spec(c) for c in steps], steps_completed=0)
        assets = assets or TownAssets.load(cfg.town if cfg.net is None else None, cfg.net, cfg.additional)
        try:
            st = start_episode(cfg, assets, steps, out_dir)
        except CommandError as e:  # what this place cannot offer the command (no bus stop, no room): not an error
            raise _Ungroundable(str(e)) from None
        world, goal, camera, renderer = st.world, st.goal, st.camera, st.renderer
        result["spawn"] = {"lane": st.spawn_lane, "pos_m": round(st.spawn_pos_m, 3)}
        result["goal"] = {"x_m": round(float(goal.point[0]), 3), "y_m": round(float(goal.point[1]), 3),
                          "lane": goal.lane_id, "landmark": goal.landmark_id}
        stepped = on_step
        if video and out_dir is not None:
            from cosim.video import EpisodeVideo

            vid = EpisodeVideo(Path(out_dir) / "episode.mp4", assets.netmap, world.ego_centre(), goal.region)

            def stepped(w, r, g):
                if on_step is not None:
                    on_step(w, r, g)
                vid.add(w, r, g, trace.plans[-1] if trace.plans else None)
        loop0 = time.perf_counter()
        _loop(cfg, world, goal, camera, renderer, transport, trace, result, on_observation, stepped, steps,
              assets.scene)
        result["loop_wall_seconds"] = round(time.perf_counter() - loop0, 4)
    except _Ungroundable as e:
        result["termination"] = "step_ungroundable"
        result["error"] = f"step 1 ({result['steps'][0]}): {e} ({'net' if cfg.net else 'town'} {place})"
    except CommandError as e:
        result["termination"], result["error"] = "error", f"command: {e} ({'net' if cfg.net else 'town'} {place})"
    except Exception as e:  # a broken episode is reported, never hidden
        result["termination"], result["error"] = "error", f"{type(e).__name__}: {e}"
        result["traceback"] = traceback.format_exc(limit=-4)
    finally:
        if vid is not None:
            vid.close()
            result["video_frames"] = vid.frames
        if world is not None:
            try:
                trace.vehicles = list(world.vehicles())  # where the traffic was at the end, for the top-down
            except Exception:
                pass
            world.close()
    result.update(_metrics(trace, goal))
    result["rejected_messages"] = transport.decoder.rejected_total
    result["rejected_reasons"] = dict(sorted(transport.decoder.rejected.items()))
    result["wall_seconds"] = round(time.perf_counter() - wall0, 3)
    if out_dir is not None and not (pictures == "failed" and result["success"]):
        write_artefacts(Path(out_dir), cfg, result, trace, goal, assets, renderer, pictures != "none")
    return result


@dataclass
class EpisodeStart:
    """A world with the ego spawned and its first goal grounded, ready for the loop."""

    world: World
    goal: Goal
    camera: CameraModel
    renderer: Renderer
    spawn_lane: str
    spawn_pos_m: float


def start_episode(cfg: EpisodeConfig, assets: TownAssets, steps: list[AtomicCommand],
                  workdir: Path | None = None) -> EpisodeStart:
    """Seeded scenario, traffic, warm-up, spawn and the first goal (shared by `run_episode` and the
    Gymnasium env). The caller closes the world; it is closed here if starting fails."""
    rng = seed_streams(cfg.seed)
    scen = plan_steps(assets.scene, steps, rng["scenario"])
    trips = traffic_trips(assets.netmap, cfg.traffic, rng["demand"], cfg.warmup_s + cfg.max_sim_s + 10.0)
    world = World(assets.town, assets.scene, workdir=workdir, obstacles=assets.render_cache.obstacles())
    try:
        world.start(routes_xml(assets.netmap, trips, scen.parked), int(rng["sumo"].integers(2**31 - 1)))
        world.warmup(cfg.warmup_s)
        world.spawn_ego(scen.spawn_lane, scen.spawn_pos_m, scen.spawn_speed_mps, scen.route)
        goal = _ground_with_room(steps[0], assets.scene, world)
    except BaseException:
        world.close()
        raise
    if cfg.goal_hint:  # an agent without the hint chooses its own way at junctions (Plan.turn)
        world.route = goal.route
    camera = CameraModel.front(cfg.width_px, cfg.height_px)
    renderer = Renderer(assets.scene, camera, cfg.weather, seed=int(rng["render"].integers(2**31 - 1)),
                        cache=assets.render_cache)
    return EpisodeStart(world, goal, camera, renderer, scen.spawn_lane, scen.spawn_pos_m)


def episode_steps(cfg: EpisodeConfig) -> list[AtomicCommand]:
    """The steps success is judged against: `cfg.steps`, or those of the command's own phrasings."""
    if cfg.steps:
        return [parse_step_spec(s) for s in cfg.steps]
    return parse_steps(cfg.command)


def _ground_with_room(cmd: AtomicCommand, scene: StaticScene, world: World) -> Goal:
    ego = EgoOnMap(world.ego_lane, world.ego_lane_pos_m, world.route,
                   world.ego_params.length_m, world.ego_params.width_m)
    goal = ground(cmd, scene, ego, world.vehicles(), allow_blocked=True)
    for vid in goal.blocking:  # the scenario frees the space behind a "park behind" target
        world.remove_vehicle(vid)
    return goal


def ego_controller(world: World) -> TrackingController:
    """The default controller, with the ego's own limits."""
    p = world.ego_params
    return TrackingController(p.wheelbase_m, p.max_steer_rad, p.max_steer_rate_radps, p.max_accel_mps2,
                              p.max_decel_mps2)


def drive_step(world: World, ctrl: TrackingController, plan: WorldPlan | None) -> tuple[float, float]:
    """Track `plan` for one simulation step on the kinematic bicycle and step the world; the new
    (yaw, speed) of the ego."""
    e, p = world.ego, world.ego_params
    a, steer = ctrl.command(e.x_m, e.y_m, e.yaw_rad, e.speed_mps, e.steer_rad, plan, world.sim_time_s, STEP_S)
    x, y, yaw, v = bicycle_step(e.x_m, e.y_m, e.yaw_rad, e.speed_mps, a, steer, p.wheelbase_m, STEP_S,
                                p.max_speed_mps)
    world.set_ego(EgoPose(x, y, yaw, v, (v - e.speed_mps) / STEP_S, steer))
    world.step()
    return yaw, v


def _loop(cfg, world: World, goal: Goal, camera, renderer: Renderer, transport, trace, result, on_observation,
          on_step=None, steps: list[AtomicCommand] | None = None, scene: StaticScene | None = None):
    p = world.ego_params
    track = result["track"]  # the run's track, as run_episode records it
    ctrl = ego_controller(world)
    replan = max(int(round(cfg.replan_every_s / STEP_S)), 1)
    strip_every = replan * max(int(round(cfg.strip_every_s / cfg.replan_every_s)), 1)
    n_steps = int(round(cfg.max_sim_s / STEP_S))
    judge = StepJudge(goal, world.nm)
    plan_w: WorldPlan | None = None
    latency = int(round(cfg.plan_latency_s / STEP_S))
    pending = None  # (observation step, ego pose then, sim time then, loop index the plan is due)
    steps = steps or [goal.command]
    step_i = 0
    prev_lane = world.ego_lane
    result["red_light_runs"] = 0
    inf = Infractions()
    blocked = BlockedClock()
    start_dist = float(np.hypot(*(world.ego_centre() - goal.point)))
    n_plans, plan_ms = 0, []
    min_obstacle = math.inf
    t_start = world.sim_time_s
    transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "started", cfg.command))
    termination = "timeout"

    turn_applied = ""

    def steer_route(turn: str) -> None:
        """Route the ego the way the agent says at the next junction; once per intention."""
        nonlocal turn_applied
        if turn not in TURNS or turn == turn_applied:
            return
        if turn == "":
            turn_applied = ""
            return
        new = route_with_turn(world.nm, world.ego_lane, world.ego_lane_pos_m, world.route, turn)
        if new is not None:
            world.route = new
            turn_applied = turn

    def install(obs_step, pose_then, t_then) -> bool:
        nonlocal plan_w, n_plans
        plan = transport.receive_plan(obs_step, cfg.agent_timeout_s)
        if plan is None:
            return False
        n_plans += 1
        plan_ms.append(plan.compute_ms)
        if plan.mask:  # an agent that predicts the goal shows what it saw
            trace.predicted[obs_step] = (plan.mask, plan.goal_x_m, plan.goal_y_m)
        if not cfg.goal_hint:
            steer_route(plan.turn)
        plan_w = plan_to_world(plan, pose_then, t_then, plan.stops)
        trace.plans.append(plan_w.xy)
        return True

    for k in range(n_steps):
        e = world.ego
        if pending is not None and k >= pending[3]:
            if not install(*pending[:3]):
                termination = "agent_timeout"
                break
            pending = None
        if k % replan == 0:
            snap = world.snapshot()
            pose = (e.x_m, e.y_m, e.yaw_rad)
            # frames are drawn when something reads them: the agent, or the strip now and then
            keep = k % strip_every == 0
            frame = None
            if transport.wants_frames or keep:
                frame = renderer.render(pose, world.vehicles(), tl_states(world), frame_index=world.step_index,
                                        with_labels=False)
            obs = observation(cfg, world, goal, camera, snap, frame.image if transport.wants_frames else None, track)
            if on_observation is not None:
                on_observation(obs)
            transport.send_observation(obs)
            pending = (obs.step, e, world.sim_time_s, k + latency)
            if plan_w is None or latency == 0:  # nothing to drive on yet, or plain lockstep: wait now
                if not install(*pending[:3]):
                    termination = "agent_timeout"
                    break
                pending = None
            if keep:
                trace.frames.append((world.step_index, frame.image, pose))
            for ob in snap.obstacles:  # centre to centre
                min_obstacle = min(min_obstacle, math.hypot(ob.x_m - p.centre_m, ob.y_m))
        yaw, v = drive_step(world, ctrl, plan_w)
        c = world.ego_centre()
        moved = float(np.hypot(*(c - trace.xy[-1]))) if trace.xy else 0.0
        trace.t_s.append(world.sim_time_s)
        trace.xy.append(c)
        trace.yaw.append(yaw)
        trace.speed.append(v)
        if on_step is not None:
            on_step(world, renderer, goal)
        if world.ego_lane != prev_lane:
            ran = world.red_light_crossed(prev_lane, world.ego_lane)
            if ran:
                result["red_light_runs"] += 1
                inf.red_light_runs += 1
                transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "red_light",
                                                     ran))
            prev_lane = world.ego_lane
        inf.driven_m += moved
        hits = world.ego_collisions()
        static_hits = world.ego_static_hits()
        if hits or static_hits:
            parked = {veh.id for veh in world.vehicles() if veh.parked}
            inf.collisions_parked += sum(h in parked for h in hits)
            inf.collisions_vehicle += sum(h not in parked for h in hits)
            inf.collisions_static += len(static_hits)
            result["collisions"] = len(hits) + len(static_hits)
            result["collided_with"] = hits + static_hits
            transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "collision",
                                                 ",".join(hits + static_hits)))
            termination = "collision"
            break
        if world.ego_offroad():
            inf.offroad_s += STEP_S
            inf.offroad_m += moved
            if not result["offroad"]:
                result["offroad"] = True
                transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "offroad", ""))
        if world.ego_wrong_way():
            if inf.wrong_way_s == 0.0:
                transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "wrong_way", ""))
            inf.wrong_way_s += STEP_S
            inf.wrong_way_m += moved
        if blocked.update(c, STEP_S, world.ego_facing_red()) >= BLOCKED_AFTER_S:
            inf.blocked = 1
            termination = "blocked"
            transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "blocked", ""))
            break
        was_passed = judge.passed
        verdict = judge.update(c, v, world.ego_lane, result["offroad"])
        result["final_goal_distance_m"] = dist = judge.distance_m
        if judge.passed and not was_passed:
            result["passed_on_target_lane"] = judge.passed_on_target_lane
            if goal.mode == "slow":
                result["speed_near_goal_mps"] = round(judge.speed_near_goal_mps, 3)
        if verdict == REACHED_OFFROAD:
            termination = "goal_reached"  # reached, but not without leaving the road
            break
        if verdict == DONE:
            result["steps_completed"] += 1
            step_i += 1
            if step_i >= len(steps):
                termination = "goal_reached"
                result["success"] = True
                result["success_2m"] = dist <= 2.0
                break
            transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "step_done",
                                                 step_spec(goal.command)))
            try:
                goal = _ground_with_room(steps[step_i], scene, world)
            except CommandError as err:
                termination = "step_ungroundable"
                result["error"] = f"step {step_i + 1} ({step_spec(steps[step_i])}): {err}"
                break
            if cfg.goal_hint:
                world.route = goal.route
            result.setdefault("goals", [dict(result["goal"])]).append(
                {"x_m": round(float(goal.point[0]), 3), "y_m": round(float(goal.point[1]), 3),
                 "lane": goal.lane_id, "landmark": goal.landmark_id})
            judge = StepJudge(goal, world.nm)
            result["final_goal_distance_m"] = start_dist = float(np.hypot(*(c - goal.point)))
    result["termination"] = termination
    completion = route_completion(result["steps_completed"], len(steps), start_dist, result["final_goal_distance_m"],
                                  result["success"])
    result["infractions"] = inf.to_dict()
    result["route_completion"] = round(completion, 4)
    result["driving_score"] = round(driving_score(inf, completion), 4)
    result["sim_seconds"] = round(world.sim_time_s - t_start, 3)
    result["n_plans"] = n_plans
    result["agent_reads_frames"] = bool(transport.wants_frames)
    result["mean_plan_ms"] = float(np.mean(plan_ms)) if plan_ms else 0.0
    result["plan_ms_p50"] = float(np.percentile(plan_ms, 50)) if plan_ms else 0.0
    result["plan_ms_p99"] = float(np.percentile(plan_ms, 99)) if plan_ms else 0.0
    result["min_obstacle_distance_m"] = None if min_obstacle == math.inf else round(min_obstacle, 3)
    if result["final_goal_distance_m"] is not None:
        result["final_goal_distance_m"] = round(result["final_goal_distance_m"], 4)
    transport.publish_event(EpisodeEvent(cfg.run_id, world.step_index, world.sim_time_s, "terminated", termination))


def tl_states(world: World) -> dict:
    """(tl id, link index) -> r/y/g for every traffic light, as the renderer wants them."""
    out = {}
    for tl_id in world.nm.tl_junctions:
        state = world.sumo.trafficlight.getRedYellowGreenState(tl_id)
        for i, ch in enumerate(state):
            out[(tl_id, i)] = "g" if ch in "Gg" else "y" if ch in "yY" else "r"
    return out


def write_artefacts(out: Path, cfg: EpisodeConfig, result: dict, trace: EpisodeTrace, goal: Goal | None,
                    assets: TownAssets | None, renderer: Renderer | None = None, pictures: bool = True) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    (out / "result.json").write_text(json.dumps(result, indent=2, sort_keys=True))
    if pictures and trace.frames and renderer is not None and goal is not None:
        cv2.imwrite(str(out / "camera_strip.png"), camera_strip(trace, cfg.strip_frames, renderer, goal))
    if pictures and assets is not None and trace.xy:
        cv2.imwrite(str(out / "topdown.png"), topdown(assets, trace, goal))


def shade_goal(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A copy of `img` with the goal region `mask` shaded green (the strip's and the video's look)."""
    over = img.copy()
    over[mask > 0] = (0.5 * over[mask > 0] + np.array([0, 110, 0])).astype(np.uint8)
    return over


def camera_strip(trace: EpisodeTrace, n: int, renderer: Renderer, goal: Goal, width: int = 320) -> np.ndarray:
    """`n` frames spread over the episode, the true goal region shaded green; where the agent sent its
    prediction, the predicted goal region shaded blue and the goal it drove to as a red dot."""
    idx = np.unique(np.linspace(0, len(trace.frames) - 1, min(n, len(trace.frames))).round().astype(int))
    tiles = []
    for i in idx:
        step, img, pose = trace.frames[i]
        over = shade_goal(img, renderer.goal_mask(pose, goal.region))
        if step in trace.predicted:
            png, gx, gy = trace.predicted[step]
            pm = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
            if pm is not None:
                pm = cv2.resize(pm, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
                over[pm > 0] = (0.55 * over[pm > 0] + np.array([110, 40, 0])).astype(np.uint8)
            uv, ok = renderer.cam.project(np.array([[gx, gy, 0.0]]))
            if ok[0]:
                cv2.circle(over, (int(uv[0, 0]), int(uv[0, 1])), 7, (0, 0, 230), -1)
        h = int(round(img.shape[0] * width / img.shape[1]))
        tile = cv2.resize(over, (width, h), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"t={step * STEP_S:.1f}s", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        tiles.append(tile)
    return np.hstack(tiles)


def topdown(assets: TownAssets, trace: EpisodeTrace, goal: Goal | None, margin_m: float = 40.0) -> np.ndarray:
    from cosim.video import GOAL_BGR, PARKED_BGR, VEHICLE_BGR, draw_legend, draw_traffic
    from sumo_scenarios.topdown import Canvas, draw_net

    xy = np.asarray(trace.xy)
    pts = [xy] + ([goal.region] if goal is not None else [])
    allp = np.vstack(pts)
    canvas = Canvas.fit(allp.min(0), allp.max(0), max_px=900, margin_m=margin_m)
    draw_net(assets.netmap, canvas, labels=True)
    if goal is not None:
        canvas.fill(goal.region, GOAL_BGR)
        canvas.dot(goal.point, (0, 0, 200), 5)
    for plan in trace.plans[:: max(len(trace.plans) // 12, 1)]:
        canvas.line(plan, (200, 160, 60), 1)
    canvas.line(xy, (200, 40, 20), 2)
    canvas.dot(xy[0], (0, 160, 0), 5)
    draw_traffic(canvas, trace.vehicles)
    draw_legend(canvas.image, [("driven path", (200, 40, 20)), ("start", (0, 160, 0)), ("goal", GOAL_BGR),
                               ("plans", (200, 160, 60)), ("car (at the end)", VEHICLE_BGR["car"]),
                               ("parked", PARKED_BGR)])
    return canvas.image
