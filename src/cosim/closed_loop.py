"""The closed loop: an `Episode` stepped with an agent's plans, observed and judged, into an `EpisodeResult`.

    result = run_episode(EpisodeConfig(town="grid", command="Stop at the bus stop"),
                         InProcTransport(OracleAgent()))

Every replan interval the loop sends an `Observation` and the agent's `Plan` takes effect
`plan_latency_s` later (`PlanPipeline`); every simulation step the episode runs its checks and
its judge (`Episode.step`); the events go to the transport as they happen.
"""
from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.comfort import comfort_metrics
from cosim.controller import WorldPlan
from cosim.episode import Episode, EpisodeConfig, TownAssets, episode_steps, plan_to_world
from cosim.infractions import driving_score, route_completion
from cosim.pictures import write_artefacts
from cosim.result import EpisodeResult
from cosim.route import route_with_turn
from cosim.trace import EpisodeTrace, StripFrame
from cosim.transport import SimTransport
from cosim.world import STEP_S, EgoPose, World
from lego_protocol.commands import PAPER_TYPE, CommandError, step_spec
from lego_protocol.messages import TURNS, EpisodeEvent, Observation, Plan


class _Ungroundable(Exception):
    """The scenario cannot ground the first step here (ends the episode as step_ungroundable)."""


@dataclass(frozen=True)
class PendingPlan:
    """An observation sent, its plan not yet in effect."""

    obs_step: int
    pose: EgoPose  # the ego when it was observed: the plan is in that frame
    t_s: float  # sim time of the observation
    due_k: int  # the loop step from which the plan drives


class PlanPipeline:
    """Observations out, plans back. A plan takes effect `latency_steps` simulation steps after
    its observation (0: at once, the simulator waiting for it); meanwhile the world drives on
    under the plan before. `on_plan(plan, obs_step, world_plan)` sees each plan as it arrives."""

    def __init__(self, transport: SimTransport, timeout_s: float, latency_steps: int, on_plan):
        self.transport, self.timeout_s, self.latency, self.on_plan = transport, timeout_s, latency_steps, on_plan
        self.current: WorldPlan | None = None
        self.pending: PendingPlan | None = None
        self.plan_ms: list[float] = []

    def send(self, obs: Observation, pose: EgoPose, t_s: float, k: int) -> bool:
        """Send `obs`; with nothing to drive on yet, or in plain lockstep, wait for its plan now.
        False: the agent did not answer in time."""
        self.transport.send_observation(obs)
        self.pending = PendingPlan(obs.step, pose, t_s, k + self.latency)
        if self.current is None or self.latency == 0:
            return self._install()
        return True

    def tick(self, k: int) -> bool:
        """At loop step `k`: put the pending plan in effect when it is due. False: the agent timed out."""
        if self.pending is not None and k >= self.pending.due_k:
            return self._install()
        return True

    def _install(self) -> bool:
        p, self.pending = self.pending, None
        plan = self.transport.receive_plan(p.obs_step, self.timeout_s)
        if plan is None:
            return False
        self.plan_ms.append(plan.compute_ms)
        self.current = plan_to_world(plan, p.pose, p.t_s, plan.stops)
        self.on_plan(plan, p.obs_step, self.current)
        return True


class RouteSteering:
    """For an agent that chooses its own way (no goal hint): route the ego the way its plan says
    at the next junction, once per intention."""

    def __init__(self, world: World):
        self.world, self.applied = world, ""

    def steer(self, turn: str) -> None:
        if turn not in TURNS or turn == self.applied:
            return
        if turn == "":
            self.applied = ""
            return
        w = self.world
        new = route_with_turn(w.nm, w.ego_lane, w.ego_lane_pos_m, w.route, turn)
        if new is not None:
            w.route, self.applied = new, turn


class EpisodeRunner:
    """One started episode driven by the agent behind `transport` until it ends."""

    def __init__(self, ep: Episode, transport: SimTransport, on_observation=None, on_step=None, on_labels=None):
        cfg = ep.cfg
        self.ep, self.transport, self.on_observation, self.on_step = ep, transport, on_observation, on_step
        self.on_labels = on_labels  # (sim time s, label image) of every observation's frame, if given
        self.track = cfg.track or "privileged"
        self.replan = max(int(round(cfg.replan_every_s / STEP_S)), 1)
        self.strip_every = self.replan * max(int(round(cfg.strip_every_s / cfg.replan_every_s)), 1)
        self.steering = RouteSteering(ep.world)
        self.pipeline = PlanPipeline(transport, cfg.agent_timeout_s, int(round(cfg.plan_latency_s / STEP_S)),
                                     self._on_plan)
        self.min_obstacle_m = math.inf

    def _event(self, kind: str, detail: str = "") -> None:
        w = self.ep.world
        self.transport.publish_event(EpisodeEvent(self.ep.cfg.run_id, w.step_index, w.sim_time_s, kind, detail))

    def _on_plan(self, plan: Plan, obs_step: int, world_plan: WorldPlan) -> None:
        tr = self.ep.trace
        if plan.mask:  # an agent that predicts the goal shows what it saw
            tr.predicted[obs_step] = (plan.mask, plan.goal_x_m, plan.goal_y_m)
        if not self.ep.cfg.goal_hint:
            self.steering.steer(plan.turn)
        tr.plans.append(world_plan.xy)

    def _observe(self, k: int) -> bool:
        """Send the observation of now (a frame drawn if the agent or the strip reads it). False:
        the agent timed out."""
        ep, w = self.ep, self.ep.world
        snap, e = w.snapshot(), w.ego
        keep = k % self.strip_every == 0
        wants = self.transport.wants_frames
        labels = self.on_labels is not None
        frame = ep.render(with_labels=labels) if wants or labels else None
        if labels:
            self.on_labels(w.sim_time_s, frame.labels)
        obs = ep.observe(snap, frame.image if wants else None, self.track)
        if self.on_observation is not None:
            self.on_observation(obs)
        ok = self.pipeline.send(obs, e, w.sim_time_s, k)
        if ok and keep:  # drawn for the strip only if its pictures are written
            pose = (e.x_m, e.y_m, e.yaw_rad)
            ep.trace.frames.append(StripFrame(w.step_index, pose, frame.image) if frame is not None else
                                   StripFrame(w.step_index, pose, users=w.road_users(), tl_states=w.tl_states()))
        if ok:
            centre = w.ego_params.centre_m
            for ob in snap.obstacles:  # centre to centre
                self.min_obstacle_m = min(self.min_obstacle_m, math.hypot(ob.x_m - centre, ob.y_m))
        return ok

    def run(self) -> str:
        """Drive until the episode ends; its termination."""
        ep = self.ep
        self._event("started", ep.cfg.command)
        termination = "timeout"
        for k in range(int(round(ep.cfg.max_sim_s / STEP_S))):
            if not self.pipeline.tick(k) or (k % self.replan == 0 and not self._observe(k)):
                termination = "agent_timeout"
                break
            out = ep.step(self.pipeline.current, self.on_step)
            for kind, detail in out.events:
                self._event(kind, detail)
            if out.termination:
                termination = out.termination
                break
        self._event("terminated", termination)
        return termination

    def fill(self, r: EpisodeResult, termination: str) -> None:
        """The loop's part of the result."""
        ep, inf = self.ep, self.ep.infractions
        r.termination = termination
        r.success = ep.success
        r.steps_completed = ep.steps_completed
        r.final_goal_distance_m = ep.final_goal_distance_m
        if ep.success:
            r.success_2m = ep.final_goal_distance_m <= 2.0
        if ep.collided_with:
            r.collisions, r.collided_with = len(ep.collided_with), list(ep.collided_with)
        r.offroad = ep.offroad
        r.passed_on_target_lane, r.speed_near_goal_mps = ep.passed_on_target_lane, ep.speed_near_goal_mps
        if ep.error:
            r.error = ep.error
        if len(ep.goals) > 1:
            r.goals = [_goal_dict(g) for g in ep.goals]
        completion = route_completion(ep.steps_completed, len(ep.steps), ep.start_distance_m,
                                      ep.final_goal_distance_m, ep.success)
        r.red_light_runs = inf.red_light_runs
        r.infractions = inf.to_dict()
        r.route_completion = round(completion, 4)
        r.driving_score = round(driving_score(inf, completion), 4)
        r.sim_seconds = round(ep.world.sim_time_s - ep.t_start_s, 3)
        ms = self.pipeline.plan_ms
        r.n_plans = len(ms)
        r.agent_reads_frames = bool(self.transport.wants_frames)
        r.mean_plan_ms = float(np.mean(ms)) if ms else 0.0
        r.plan_ms_p50 = float(np.percentile(ms, 50)) if ms else 0.0
        r.plan_ms_p99 = float(np.percentile(ms, 99)) if ms else 0.0
        r.min_obstacle_distance_m = None if self.min_obstacle_m == math.inf else round(self.min_obstacle_m, 3)
        if r.final_goal_distance_m is not None:
            r.final_goal_distance_m = round(r.final_goal_distance_m, 4)


def _goal_dict(goal) -> dict:
    return {"x_m": round(float(goal.point[0]), 3), "y_m": round(float(goal.point[1]), 3),
            "lane": goal.lane_id, "landmark": goal.landmark_id}


def _with_video(on_step, vid, ep: Episode):
    """`on_step`, then a video frame of the step (with the plan in effect), if there is a video."""
    if vid is None:
        return on_step

    def stepped(w, rend, g):
        if on_step is not None:
            on_step(w, rend, g)
        vid.add(w, rend, g, ep.trace.plans[-1] if ep.trace.plans else None)
    return stepped


def run_episode(cfg: EpisodeConfig, transport: SimTransport, assets: TownAssets | None = None,
                out_dir: Path | None = None, on_observation=None, agent_name: str = "",
                transport_name: str = "", on_step=None, pictures: str = "all", video: bool = False,
                on_labels=None) -> EpisodeResult:
    """Run one episode and return its result (also written to `out_dir`/result.json).

    `on_step(world, renderer, goal)`, if given, is called after every simulation step: the
    dataset recorder and live monitors read the world there (the agent never sees it).
    `pictures`: "all" writes result, config and pictures to `out_dir`; "failed" only for an
    episode that did not succeed (a suite's choice); "none" only result.json and config.json.
    `video`: also `out_dir`/episode.mp4 (cosim.video), one frame per simulation step.
    `on_labels(sim_time_s, labels)`: the label image of the frame drawn at each observation (a recorder's).
    """
    wall0 = time.perf_counter()
    r = EpisodeResult.of(cfg, agent_name, transport_name)
    place = r.town
    ep = vid = None
    try:
        steps = episode_steps(cfg)
        cmd = steps[0]
        composite = len(steps) > 1 or (cmd.kind == "keep_lane" and bool(cmd.target))
        r.command_kind, r.paper_type, r.mode = cmd.kind, "III" if composite else PAPER_TYPE[cmd.kind], cmd.mode
        r.steps, r.steps_completed = [step_spec(c) for c in steps], 0
        assets = assets or TownAssets.load(cfg.town if cfg.net is None else None, cfg.net, cfg.additional)
        try:
            ep = Episode.start(cfg, assets, steps, out_dir)
        except CommandError as e:  # what this place cannot offer the command (no bus stop, no room): not an error
            raise _Ungroundable(str(e)) from None
        r.spawn = {"lane": ep.spawn_lane, "pos_m": round(ep.spawn_pos_m, 3)}
        r.goal = _goal_dict(ep.goal)
        if video and out_dir is not None:
            from cosim.video import EpisodeVideo

            vid = EpisodeVideo(Path(out_dir) / "episode.mp4", assets.netmap, ep.world.ego_centre(), ep.goal.region)
        loop0 = time.perf_counter()
        runner = EpisodeRunner(ep, transport, on_observation, _with_video(on_step, vid, ep), on_labels)
        runner.fill(r, runner.run())
        r.loop_wall_seconds = round(time.perf_counter() - loop0, 4)
    except _Ungroundable as e:
        r.termination = "step_ungroundable"
        r.error = f"step 1 ({r.steps[0]}): {e} ({'net' if cfg.net else 'town'} {place})"
    except CommandError as e:
        r.termination, r.error = "error", f"command: {e} ({'net' if cfg.net else 'town'} {place})"
    except Exception as e:  # a broken episode is reported, never hidden
        r.termination, r.error = "error", f"{type(e).__name__}: {e}"
        r.traceback = traceback.format_exc(limit=-4)
    finally:
        if vid is not None:
            vid.close()
            r.video_frames = vid.frames
        if ep is not None:
            ep.close()
    trace = ep.trace if ep is not None else EpisodeTrace()
    goal = ep.goals[0] if ep is not None else None  # the first step's: comfort and pictures are measured to it
    for k, v in comfort_metrics(trace.speed, trace.yaw, trace.xy, goal).items():
        setattr(r, k, v)
    r.rejected_messages = transport.decoder.rejected_total
    r.rejected_reasons = dict(sorted(transport.decoder.rejected.items()))
    r.wall_seconds = round(time.perf_counter() - wall0, 3)
    if out_dir is not None and not (pictures == "failed" and r.success):
        write_artefacts(Path(out_dir), cfg, r.to_dict(), trace, goal, assets.netmap if assets else None,
                        ep.renderer if ep is not None else None, pictures != "none")
    return r
