"""The learned LeGo-Drive agent: a camera frame and a person's words in, a Plan out; no goal hint.

Each replan:
1. The command is understood once (`lego_drive.language`): atomic steps, or a refusal. A
   refused command is never driven: the agent holds the car where it is and says why
   (`self.refusal`); the runner refuses before the episode starts, with the same code.
2. The goal network sees the frame with the current step's text — the step in the
   grammar's own first wording, the language the network was trained on — and predicts the
   goal mask and pixel; the pixel meets the ground through the frame's camera.
3. The goal is kept in the world frame (the snapshot carries the ego's pose) and refined
   while the target is in view. A stop or slow-down goal is driven to only once three
   predictions in a row agree on its place while the car moved (a target too far to see is
   predicted at the network's prior range, a point that moves with the car); until then the
   car keeps its lane and looks. Refinement is a running mean over successive predictions, each weighted
   by the mask's confidence and by the inverse variance of its depth (range^-4: a far goal's
   depth is a few pixels of height), old ones fading. A goal near the car, or a lane goal once settled, is frozen, so a target
   that leaves the frame as the car comes close (a bus stop beside it) is still driven to.
4. The plan is the planner agent's with that goal: the oracle's longitudinal rules (stop at
   the goal, the gap to the vehicle ahead, red lights, yielding) set the terminal state and
   the checkpoint's NeuralPlanner plans the trajectory with the differentiable optimizer.
5. A step is done when the car has passed its goal (lanes, turns, slow-downs) or stood
   still beside it (stops); then the next step's goal is predicted from the next frame.
6. The agent is given no route: for a turn step its plans say which way to go at the next
   junction (`Plan.turn`), and the simulator routes the car that way.

The success mode (stop, pass, slow) comes from the understood intent, never from the runner.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import torch

from lego_drive.agents.learned_config import DEFAULT_CONFIG, LearnedAgentConfig, with_thresholds
from lego_drive.agents.learned_goal import (GoalEstimator, GoalTrack, _pose, behind_named_vehicle, lane_led_into,
                                            lane_point, onto_lane, plausible, snap_to_lane,
                                            space_behind)
from lego_drive.agents.learned_progress import TURN_OF_KIND, StepProgress
from lego_drive.agents.planner import PlannerAgent
from lego_protocol.commands import MODE_OF_KIND, AtomicCommand
from lego_protocol.frames import decode_frame
from lego_protocol.messages import GoalHint, Observation, Plan
from lego_protocol.snapshot import EgoState, LaneLine
from lego_drive.data.dataset import scene_arrays
from lego_drive.data.grammar import POI_WORDS, TEMPLATES, VEHICLE_WORDS, intent_key
from lego_drive.data.projection import scaled_camera
from lego_drive.frenet import FrenetFrame
from lego_drive.model import goal_confidence, pixel_to_ground
from lego_protocol import geometry as geo

# what tests and users import from here, besides the agent
__all__ = ["AgentError", "DEFAULT_CONFIG", "GoalTrack", "LearnedAgentConfig", "LeGoDriveAgent", "STATES",
           "behind_named_vehicle", "lane_end_goal", "load_agent_checkpoint", "model_inputs", "plausible", "settle_decel",
           "snap_to_lane", "space_behind", "step_text"]

class AgentError(ValueError):
    """The learned agent cannot start: a missing, corrupt or foreign checkpoint, a bad text encoder
    (bad input: the CLI ends with exit status 2 and this reason)."""


def step_text(step: AtomicCommand) -> str:
    """The grammar's first wording of a step: what the goal network reads for it."""
    key = intent_key(step.kind, step.target)
    text = TEMPLATES[key][0]
    d = "left" if step.kind.endswith("left") else "right"
    text = text.replace("{dir}", d).replace("{Dir}", d.capitalize())
    if "{poi}" in text:
        text = text.replace("{poi}", POI_WORDS[step.target][0])
    if "{veh}" in text:
        text = text.replace("{veh}", VEHICLE_WORDS[step.target][0])
    side = f" on the {step.side}" if step.side else ""
    return text.replace("{side}", side)


def settle_decel(speed_mps: float, ahead_m: float, max_decel_mps2: float) -> float:
    """The braking that brings a car at `speed_mps` to rest `ahead_m` on (v^2 / 2d), at most
    `max_decel_mps2` (the most at or past the goal)."""
    if ahead_m <= 0.0:
        return max_decel_mps2
    return min(max_decel_mps2, speed_mps ** 2 / (2.0 * ahead_m))


def lane_end_goal(line: LaneLine, ego: EgoState, margin_m: float) -> np.ndarray | None:
    """Where the body centre stops (ego frame) to leave the front `margin_m` short of the end of a lane
    that ends within its line (`LaneLine.ends`), or None where the lane goes on."""
    if not line.ends or len(line.s_m) < 2:
        return None
    fr = FrenetFrame(line.centre, float(line.s_m[0]))
    xy, _ = fr.to_cartesian(np.array([float(line.s_m[-1]) - margin_m - ego.length_m / 2.0]), np.array([0.0]))
    return xy[0]


# what the agent is doing in the step under way (LeGoDriveAgent.state)
SEEKING = "seeking"  # no goal seen yet: keep to the lane and look
CONFIRMING = "confirming"  # a stop or slow-down goal seen, not yet confirmed: approach at a speed that can stop
TRACKING = "tracking"  # drive to the goal
SETTLING = "settling"  # at a stop goal at walking pace: come to rest
DONE = "done"  # the last step done (or the command refused): hold a final stop, else drive on
STATES = (SEEKING, CONFIRMING, TRACKING, SETTLING, DONE)


@dataclass
class _Episode:
    run_id: str
    command: str
    steps: tuple[AtomicCommand, ...] = ()
    refusal: str = ""
    progress: StepProgress = None
    goal: GoalEstimator = None
    settling_step: int = -1  # the step whose stop is being braked to (settling is not left for driving on)
    # the routed lane's centre line ahead (world, m) at the last replan on a junction: the connection and
    # the lane it leads into (`lane_led_into`)
    led_world: np.ndarray | None = None

    @property
    def step(self) -> AtomicCommand | None:
        return None if self.progress.finished else self.steps[self.progress.index]


def model_inputs(obs: Observation, img_bgr: np.ndarray, width_px: int, height_px: int) -> dict:
    """The tensors the model reads, built from an observation exactly as the dataset builds them."""
    snap = obs.snapshot
    if img_bgr.shape[1] != width_px or img_bgr.shape[0] != height_px:
        img_bgr = cv2.resize(img_bgr, (width_px, height_px), interpolation=cv2.INTER_AREA)
    cam = scaled_camera(obs.camera, width_px, height_px)

    def lane(line):
        return {"centre": line.centre, "s_m": line.s_m}

    scene = scene_arrays(lane(snap.ego_lane), lane(snap.left_lanes[0]) if snap.left_lanes else None,
                         lane(snap.right_lanes[0]) if snap.right_lanes else None,
                         [asdict(o) for o in snap.obstacles])
    img = torch.from_numpy(np.ascontiguousarray(img_bgr[:, :, ::-1].transpose(2, 0, 1))).float() / 255.0
    return {"image": img[None], **{k: v[None] for k, v in scene.items()},
            "ego_speed_mps": torch.tensor([float(snap.ego.speed_mps)]),
            "road_m": torch.tensor([[snap.road_right_m, snap.road_left_m]], dtype=torch.float32),
            "K": torch.from_numpy(cam.K).float()[None], "T_cam_from_ego": torch.from_numpy(cam.T_cam_from_ego).float()[None]}


def load_agent_checkpoint(checkpoint: str | None = None):
    """(model, checkpoint dict, path) of a Decoupled or E2E checkpoint (default: the shipped E2E one);
    `AgentError` with the reason for a missing, corrupt, foreign or cascade one."""
    from lego_drive.train import TrainError, load_checkpoint, shipped_checkpoint

    path = Path(checkpoint) if checkpoint else shipped_checkpoint("e2e")
    try:
        model, ck = load_checkpoint(path)
    except (TrainError, FileNotFoundError) as e:
        raise AgentError(str(e)) from None
    except Exception as e:  # a truncated or foreign file: torch's own error says little
        raise AgentError(f"{path} is not a readable LeGo-Drive checkpoint ({type(e).__name__}: {e})") from None
    if model.planner is None:
        raise AgentError(f"{path} has no NeuralPlanner (a cascade checkpoint); use a Decoupled or E2E one")
    return model, ck, str(path)


class LeGoDriveAgent:
    name = "lego-drive"
    wants_frames = True
    # lego_protocol.tracks: besides the frame it reads the lanes (goals snapped to them, the planner's Frenet
    # frame), the lights and the obstacle list (the planner's collision terms, "park behind the bike")
    track = "privileged"
    reads_goal_hint = False

    def __init__(self, checkpoint: str | None = None, config: LearnedAgentConfig | None = None,
                 keep_predictions: bool = False, text_encoder=None, understand=None, threads: int | None = 1,
                 **thresholds):
        """`thresholds`: fields of `LearnedAgentConfig` to change (`--agent-option confirm_radius_m=4`)."""
        from lego_drive.language import CommandUnderstanding
        from lego_drive.text import MiniLMEncoder, TextEncoderError

        try:  # before anything is loaded: a misspelt threshold is the user's error, said at once
            cfg = with_thresholds(config or LearnedAgentConfig(), thresholds)
        except ValueError as e:
            raise AgentError(str(e)) from None
        if threads:  # beside a simulator torch gets one core
            torch.set_num_threads(threads)
        self.model, self.checkpoint, self.checkpoint_path = load_agent_checkpoint(checkpoint)
        self.model.eval()  # once: eval() walks every module, 3 ms a call
        try:  # MiniLMEncoder checks its files' SHA-256 before it loads them
            self.encoder = text_encoder or MiniLMEncoder()
        except TextEncoderError as e:
            raise AgentError(str(e)) from None
        self.understand = understand or CommandUnderstanding(self.encoder)
        self.cfg = cfg
        self.net_cfg = self.model.goal_net.cfg
        self.planner = PlannerAgent(planner=self.model.planner)
        self.keep_predictions = keep_predictions
        self.predictions: list[dict] = []  # per replan: step, pixel, confidence, goal (ego), mask
        self.last_prediction: dict | None = None
        self.last_state = ""  # what it was doing at the last replan (one of STATES)
        self.episode: _Episode | None = None

    # -- episode state ------------------------------------------------------------------------
    def _sync(self, obs: Observation) -> _Episode:
        ep = self.episode
        if ep is None or ep.run_id != obs.run_id or ep.command != obs.command:
            u = self.understand(obs.command)
            ep = _Episode(obs.run_id, obs.command, u.steps, u.reason if u.refused else "",
                          StepProgress(len(u.steps)), GoalEstimator(self.cfg))
            self.episode = ep
            self.predictions = []
        return ep

    @property
    def refusal(self) -> str:
        return self.episode.refusal if self.episode else ""

    # -- one replan -----------------------------------------------------------------------------
    def __call__(self, obs: Observation) -> Plan:
        t0 = time.perf_counter()
        ep = self._sync(obs)
        if obs.snapshot.ego.lane_id.startswith(":"):
            line = obs.snapshot.ego_lane
            ep.led_world = geo.local_to_world(line.centre[line.s_m >= 0.0], _pose(obs.snapshot.ego))
        perceived = not ep.refusal and not ep.progress.finished
        if perceived:
            self._perceive(obs, ep)
        state = self.last_state = self.state(obs, ep)
        plan = {SEEKING: self._seeking, CONFIRMING: self._confirming, TRACKING: self._tracking,
                SETTLING: self._settling, DONE: self._done}[state](obs, ep)
        if perceived and ep.step is not None:  # the simulator routes the car the way it says at the junction
            plan.turn = TURN_OF_KIND.get(ep.step.kind, "")
        last = self.last_prediction
        if perceived and last is not None and last["step"] == obs.step:  # what it saw in this very frame
            ok, png = cv2.imencode(".png", last["mask"] * 255)
            plan.mask = png.tobytes() if ok else b""
        plan.agent = self.name
        plan.compute_ms = (time.perf_counter() - t0) * 1000.0
        return plan

    def _perceive(self, obs: Observation, ep: _Episode) -> None:
        """Predict the step's goal from this frame and judge the step; when that finishes it, the
        next step's goal is predicted from this very frame."""
        step = ep.step
        self._predict(obs, ep, step)
        self._advance(obs, ep)
        if ep.step is not None and ep.step is not step:
            self._predict(obs, ep, ep.step)

    def state(self, obs: Observation, ep: _Episode) -> str:
        """What the agent is doing now (one of `STATES`), from the step under way and its goal."""
        if ep.refusal or ep.step is None:
            return DONE
        track, mode = ep.goal.track, MODE_OF_KIND[ep.step.kind]
        if track.point is None:
            return SEEKING
        if mode != "pass" and not track.confirmed:
            return CONFIRMING
        if mode == "stop":
            if ep.settling_step == ep.progress.index:
                return SETTLING
            ego, g, cfg = obs.snapshot.ego, self._track_goal(obs, ep), self.cfg
            ahead, dist = g[0] - ego.centre_offset_m, math.hypot(g[0] - ego.centre_offset_m, g[1])
            if ego.speed_mps <= cfg.settle_mps and abs(g[1]) <= cfg.settle_lateral_m and (
                    dist <= cfg.settle_stand_m or (dist <= cfg.settle_radius_m and settle_decel(
                        ego.speed_mps, ahead, cfg.hold_decel_mps2) >= cfg.settle_min_decel_mps2)):
                ep.settling_step = ep.progress.index
                return SETTLING
        return TRACKING

    # -- what each state plans ---------------------------------------------------------------------
    def _seeking(self, obs: Observation, ep: _Episode) -> Plan:
        return self._along_lane(obs, self.cfg.search_ahead_m, "pass", kind=ep.step.kind)

    def _confirming(self, obs: Observation, ep: _Episode) -> Plan:
        speed = self.cfg.slow_approach_mps if MODE_OF_KIND[ep.step.kind] == "slow" else self.cfg.approach_mps
        return self._along_lane(obs, self.cfg.approach_ahead_m, "slow", speed, ep.step.kind)

    def _tracking(self, obs: Observation, ep: _Episode) -> Plan:
        mode = MODE_OF_KIND[ep.step.kind]
        goal_ego, on_its_lane, led = self._goal_on_lanes(obs, ep)
        passed = goal_ego[0] < obs.snapshot.ego.centre_offset_m + self.cfg.passed_margin_m
        if passed and mode == "pass":  # the turn still ahead: follow the lane
            return self._along_lane(obs, self.cfg.search_ahead_m, "pass", kind=ep.step.kind)
        if self.cfg.turn_goal_needs_road and ep.step.kind in ("turn_left", "turn_right") and \
                not ep.progress.through_junction and not on_its_lane:
            # not put on the road turned into (not in the lane window yet, or too far from it): follow the lane
            return self._along_lane(obs, self.cfg.search_ahead_m, "pass", kind=ep.step.kind)
        if passed and mode == "slow":  # on past the goal at the slow speed (slow_past_m), a slow zone just ahead
            return self._along_lane(obs, self.cfg.approach_ahead_m, "slow", self.cfg.slow_mps, ep.step.kind)
        return self._plan(obs, goal_ego, mode, kind=f"lane_{led[0]}" if led else ep.step.kind)

    def _settling(self, obs: Observation, ep: _Episode) -> Plan:
        """Brake the body centre to rest at the goal; the planner's plan instead where it stops
        sooner: a person, a vehicle or a light in those last metres."""
        ego, g = obs.snapshot.ego, self._track_goal(obs, ep)
        ahead = g[0] - ego.centre_offset_m
        if ahead > self.cfg.settle_stand_m:  # (within it the rules stand where the car is)
            rules = self._plan(obs, g, "stop", kind=ep.step.kind)
            length_m = float(geo.cumulative_length(np.column_stack([rules.x_m, rules.y_m]))[-1])
            if rules.stops and length_m < ahead - self.cfg.settle_yield_m:
                return rules
        return self._hold(obs, settle_decel(ego.speed_mps, ahead, self.cfg.hold_decel_mps2))

    def _done(self, obs: Observation, ep: _Episode) -> Plan:
        if ep.refusal or ep.steps[-1].mode == "stop":
            return self._hold(obs)  # a refused command is not driven; a final stop is held, not driven away from
        return self._along_lane(obs, self.cfg.cruise_ahead_m, "pass")

    # -- perception and progress -----------------------------------------------------------------
    @torch.no_grad()
    def _predict(self, obs: Observation, ep: _Episode, step: AtomicCommand) -> None:
        mode = MODE_OF_KIND[step.kind]
        ego = obs.snapshot.ego
        if ep.goal.freeze_if_near(ego, mode):
            return
        w, h = self.net_cfg.width_px, self.net_cfg.height_px
        batch = model_inputs(obs, decode_frame(obs), w, h)
        text = step_text(step)
        emb = self.encoder.encode([text])
        out = self.model.goal_net(batch["image"], emb)
        px = self.model.goal_pixel(out)
        goal = pixel_to_ground(px, batch["K"], batch["T_cam_from_ego"])[0].double().numpy()
        if step.target == "cafe" and mode != "pass":
            goal = goal + np.array([self.cfg.cafe_ahead_m, 0.0])
        on_lane = False
        if step.kind in ("lane_left", "lane_right") and self.cfg.lane_change_side_from_words and self.cfg.lane_snap_m > 0:
            # the words say which side; the point says how far along, whichever lane it is on
            on = lane_point(obs, step.kind, goal, self.cfg.lane_snap_m, changed=ep.progress.changed_lane)
            on_lane, goal = on is not None, goal if on is None else on
        prob = torch.sigmoid(out["mask_logits"][0, 0])
        conf = float(goal_confidence(out["mask_logits"], out.get("presence_logit"))[0])
        seen = conf >= self.cfg.min_confidence
        if step.kind == "park_behind" and self.cfg.vehicle_gate_m > 0:
            # a parking row with no such vehicle in it is not the goal yet: drive on and look
            behind = behind_named_vehicle(obs, step.target, goal, self.cfg.vehicle_gate_m, self.cfg.car_includes_van,
                                          self.cfg.park_gap_m)
            seen = seen and behind is not None
            goal = behind if behind is not None else goal
        ep.goal.add(goal, conf, seen, step.kind, mode, ego, on_named_lane=on_lane)
        scale = obs.camera.width_px / w
        self.last_prediction = {"step": obs.step, "step_index": ep.progress.index, "text": text,
                                "pixel": (px[0].double().numpy() * scale).round(2).tolist(),
                                "confidence": round(conf, 3), "goal_ego": goal.round(3).tolist(),
                                "confirmed": bool(ep.goal.track.confirmed or mode == "pass"),
                                "mask": (prob > self.net_cfg.mask_threshold).numpy().astype(np.uint8)}
        if self.keep_predictions:
            self.predictions.append(self.last_prediction)

    def _advance(self, obs: Observation, ep: _Episode) -> None:
        """The agent's own judgement of whether the current step is done."""
        ego, prog, track = obs.snapshot.ego, ep.progress, ep.goal.track
        prog.note(ego)
        mode = MODE_OF_KIND[ep.step.kind]
        if track.point is None or (mode != "pass" and not track.confirmed):
            return
        if prog.done(obs, self._track_goal(obs, ep), mode, ep.step.kind, self.cfg):
            prog.next(ego)
            if not prog.finished:
                ep.goal = GoalEstimator(self.cfg)

    @staticmethod
    def _raw_goal(obs: Observation, ep: _Episode) -> np.ndarray:
        """The current step's goal in the ego frame, where its predictions put it."""
        return geo.world_to_local([ep.goal.track.point], _pose(obs.snapshot.ego))[0]

    def _track_goal(self, obs: Observation, ep: _Episode) -> np.ndarray:
        """The current step's goal in the ego frame; a lane or turn goal on the lane its words name."""
        return self._goal_on_lanes(obs, ep)[0]

    def _goal_on_lanes(self, obs: Observation, ep: _Episode) -> tuple[np.ndarray, bool, tuple[str, LaneLine] | None]:
        """(goal, on its lane, led): the current step's goal in the ego frame, a lane or turn goal on the
        lane its words name (`lane_point`; within `lane_snap_m`, else as predicted); whether `lane_point`
        could put it there; and, for a turn past its junction, the lane beside that its connection led
        into (`_lane_led_into`), where the goal then goes."""
        g, kind, cfg = self._raw_goal(obs, ep), ep.step.kind, self.cfg
        if MODE_OF_KIND[kind] != "pass":
            return g, False, None
        led = self._lane_led_into(obs) if kind in TURN_OF_KIND and ep.progress.through_junction else None
        on = lane_point(obs, kind, g, cfg.lane_snap_m, turned=ep.progress.through_junction,
                        changed=ep.progress.changed_lane, bend_rad=cfg.turn_bend_rad)
        if cfg.lane_snap_m > 0:
            g = g if on is None else on
            if led is not None:  # past its junction, a turn's goal is on the lane the connection led into
                g = onto_lane(led[1], g)
        return g, on is not None, led

    def _lane_led_into(self, obs: Observation) -> tuple[str, LaneLine] | None:
        """(side, lane): the lane beside the car's that the last junction's connection led into, where
        the car left the junction on another (`lane_led_into`); None otherwise, on a junction, during a
        lane change, or with `follow_connection_lane` off."""
        ep, cfg = self.episode, self.cfg
        if not cfg.follow_connection_lane or ep is None or ep.led_world is None or \
                obs.snapshot.ego.lane_id.startswith(":") or (ep.step is not None and ep.step.kind in ("lane_left", "lane_right")):
            return None
        return lane_led_into(obs, ep.led_world, cfg.connection_ahead_m, cfg.connection_match_m)

    def _plan(self, obs: Observation, goal_ego: np.ndarray, mode: str, slow_mps: float | None = None,
              kind: str = "") -> Plan:
        """Plan to `goal_ego` with the planner agent; `kind` is the step under way, as the planner
        agent would read it from a hint-driven observation (it plans lane changes differently)."""
        line = obs.snapshot.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        (sg,), _ = fr.to_frenet([tuple(goal_ego)])
        heading = float(fr.heading([sg])[0])
        slow = self.cfg.slow_mps if slow_mps is None else slow_mps
        target = GoalHint(float(goal_ego[0]), float(goal_ego[1]), heading, mode, slow if mode == "slow" else 0.0,
                          np.zeros((0, 2)))
        return replace(self.planner.plan(obs.snapshot, target, kind), run_id=obs.run_id, step=obs.step)

    def _along_lane(self, obs: Observation, ahead_m: float, mode: str, slow_mps: float | None = None,
                    kind: str = "") -> Plan:
        """Follow the lane `ahead_m` on in `mode`, with no goal of the step's own to drive to; where the
        lane ends within its line, stop short of its end instead: the agent is given no route past it,
        and beyond it is no road."""
        end = lane_end_goal(obs.snapshot.ego_lane, obs.snapshot.ego, self.cfg.lane_end_margin_m)
        if end is not None:
            return self._plan(obs, end, "stop", kind=kind)
        ahead = self._lane_ahead(obs, ahead_m)
        led = self._lane_led_into(obs)
        if led is not None:  # the car left the last junction on the lane beside the one its connection led into
            return self._plan(obs, onto_lane(led[1], ahead), mode, slow_mps, f"lane_{led[0]}")
        return self._plan(obs, ahead, mode, slow_mps, kind)

    @staticmethod
    def _lane_ahead(obs: Observation, ahead_m: float) -> np.ndarray:
        line = obs.snapshot.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        (s0,), _ = fr.to_frenet([(0.0, 0.0)])
        xy, _ = fr.to_cartesian(np.array([s0 + ahead_m]), np.array([0.0]))
        return xy[0]

    def _hold(self, obs: Observation, decel_mps2: float | None = None) -> Plan:
        """Stand still (brake to a stop on the lane, at `hold_decel_mps2` unless `decel_mps2` is given):
        for a refused command, at a stop goal, or after the last stop."""
        v0 = obs.snapshot.ego.speed_mps
        decel = self.cfg.hold_decel_mps2 if decel_mps2 is None else decel_mps2
        t = np.linspace(0.0, self.cfg.hold_horizon_s, int(round(self.cfg.hold_horizon_s / self.cfg.hold_step_s)) + 1)
        v = np.maximum(v0 - decel * t, 0.0)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
        line = obs.snapshot.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        (s0,), (d0,) = fr.to_frenet([(0.0, 0.0)])
        xy, _ = fr.to_cartesian(s0 + s, np.full_like(s, d0))
        return Plan(obs.run_id, obs.step, t, xy[:, 0].copy(), xy[:, 1].copy(), v, 0.0, 0.0, True, method="hold")

    def prediction_json(self) -> list[dict]:
        return [{k: v for k, v in p.items() if k != "mask"} for p in self.predictions]
