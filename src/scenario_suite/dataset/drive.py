"""One recorded drive: an oracle episode whose frames are kept every 10 m and labelled by the annotator.

At every 0.1 s step (10 FPS of simulated time) the recorder checks how far the ego has
travelled; every `frame_every_m` (`frame_every_m_near` close to the drive's goal) it renders the camera, grounds every candidate command
from where the ego is, keeps those whose goal is visible and reachable, and picks up to one
command of each paper type. A drive that collides or leaves the road keeps no frame.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from cosim import labels as L
from cosim.annotate import EgoOnMap, Goal, ego_at_goal, ground
from lego_protocol.commands import AtomicCommand, CommandError
from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig, TownAssets
from cosim.scene import DrivableArea
from cosim.transport import InProcTransport
from lego_drive.agents.oracle import OracleAgent
from lego_drive.data.grammar import phrase
from lego_drive.data.projection import camera_from_dict, camera_to_dict, goal_mask, goal_pixel, ground_polygon_pixels
from lego_drive.data.records import SCHEMA_VERSION
from lego_protocol import geometry as geo
from lego_protocol.messages import PLAN_HORIZON_S

# What the expert is asked to do on a drive (it shapes the scene: parked bikes, bus stops, turns).
DRIVE_COMMANDS = ("Keep the lane", "Switch to the left lane", "Switch to the right lane",
                  "Turn left at the next intersection", "Turn right at the next intersection",
                  "Go straight at the intersection", "Stop at the bus stop", "Park in the parking area",
                  "Park behind the bike in front", "Park behind the car in front", "Park behind the bus in front",
                  "Stop at the cafe", "Stop at the gas station", "Stop at the food stall",
                  "Slow down at the cafe", "Slow down at the food stall", "Slow down at the gas station",
                  "Stop before the crosswalk")
# How often each drive command is drawn. Lane goals are in view on almost every frame of any drive;
# a bus stop, a parking area or a bike to park behind only on the drives that go to one, and the
# closed loop must stop at them from 60 m down to a few metres: those drives are drawn 3x as often.
# The crosswalk's (the five towns with sidewalks) too: without them 134 of 7240 first steps stopped at one.
DRIVE_WEIGHTS = (1, 1, 1, 2, 2, 1, 3, 3, 3, 2, 2, 3, 2, 2, 1, 1, 1, 3)
LANE_STEPS = [("keep_lane", "", ""), ("lane_left", "", ""), ("lane_right", "", ""), ("turn_left", "", ""),
              ("turn_right", "", ""), ("straight", "", "")]
# every object kind the benchmark asks for: a kind no frame shows is one the goal network cannot learn
# (before the crosswalk was here, the six-town model stopped before 2 of 55 crosswalks of generated_test)
OBJECT_STEPS = ([("stop_bus_stop", "", ""), ("park_area", "", ""), ("stop_crossing", "", "")]
                + [("park_behind", v, "") for v in ("bike", "car", "bus")]
                + [(k, p, s) for k in ("stop_at", "slow_at") for p in ("food_stall", "gas_station", "cafe")
                   for s in ("", "left", "right")])
FOLLOW_STEP = ("keep_lane", "car", "")


@dataclass(frozen=True)
class LabelRules:
    """What makes a goal fit to learn from (the visibility floor and the planner's reach)."""

    frame_every_m: float = 10.0
    # the last metres before a drive's own goal are where the closed loop decides to stop: frames
    # are kept this often within `near_goal_m` of it
    frame_every_m_near: float = 4.0
    near_goal_m: float = 30.0
    min_ahead_m: float = 5.0  # the goal lies at least this far in front of the rear axle
    max_distance_m: float = 60.0  # beyond this a goal region is a sliver on the horizon
    min_mask_frac: float = 0.0006  # of the frame's pixels (184 px at 640x480)
    min_visible_share: float = 0.5  # of the mask not hidden behind vehicles, shelters or buildings
    horizon_s: float = PLAN_HORIZON_S  # the planner's horizon: the goal is reachable at the legal speed
    max_stop_decel_mps2: float = 3.0  # a stop goal must be reachable without braking harder
    # type I goals are the rarest (a landmark in view), lane goals are almost always there:
    # types II and III are each kept with this probability, so that no type falls under 20 %
    lane_share: float = 0.5
    composite_share: float = 0.5
    three_step_share: float = 0.3
    # a type I or II kind is drawn with these weights among those groundable on a frame (1 for the
    # rest): the rarest landmarks would otherwise be a few percent of the data. Turns are groundable
    # on few frames (a junction within reach, its road in view): 4x took them from 139 to 152 first
    # steps of about 7000. A crosswalk is never groundable beside another landmark (a weight of 3 drew
    # the same dataset byte for byte): its frames come from the drives that stop at one
    kind_weights: tuple[tuple[str, float], ...] = (("stop_bus_stop", 4.0), ("park_area", 3.0), ("park_behind", 3.0),
                                                   ("stop_at", 2.0), ("turn_left", 4.0), ("turn_right", 4.0),
                                                   ("straight", 2.0))


@dataclass(frozen=True)
class DriveSpec:
    split: str
    index: int
    town: str
    traffic: str
    look: str
    seed: int
    width_px: int = 640
    height_px: int = 480
    net: str = ""  # a user's net (then `town` is its name)
    additional: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"d{self.index:05d}"


@dataclass
class Candidate:
    steps: tuple
    goal: Goal
    goal_ego: np.ndarray
    mask: np.ndarray
    pixel: np.ndarray
    distance_m: float


@dataclass
class DriveRecord:
    spec: DriveSpec
    command: str = ""
    termination: str = ""
    kept: bool = False
    frames: list = field(default_factory=list)  # (record dict, jpeg bytes, [mask png bytes])
    stats: dict = field(default_factory=dict)  # candidates grounded and why they were dropped


def _r(x, nd: int = 4):
    return np.round(np.asarray(x, float), nd).tolist()


def _rounded(d: dict) -> dict:
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def _lane(line) -> dict:
    return {"lane_id": line.lane_id, "centre": _r(line.centre, 3), "s_m": _r(line.s_m, 3),
            "width_m": round(float(line.width_m), 3)}


class Recorder:
    """`on_step` hook for `run_episode`: keeps a labelled frame every `frame_every_m` travelled."""

    def __init__(self, spec: DriveSpec, assets: TownAssets, rules: LabelRules, rng: np.random.Generator,
                 drive_command: str):
        self.spec, self.assets, self.rules, self.rng = spec, assets, rules, rng
        self.drive_command = drive_command
        self.drivable = DrivableArea(assets.scene)
        self.frames: list = []
        self.last_xy: np.ndarray | None = None
        self.travelled_m = 0.0
        self.stats = {"candidate_frames": 0, "grounded": 0, "behind_or_too_close": 0, "too_far": 0,
                      "unreachable": 0, "mask_too_small": 0, "occluded": 0, "pixel_outside_mask": 0, "off_drivable": 0,
                      "accepted": 0, "frames_without_command": 0}

    def __call__(self, world, renderer, _goal) -> None:
        c = world.ego_centre()
        first = self.last_xy is None
        if not first:
            self.travelled_m += float(np.hypot(*(c - self.last_xy)))
        self.last_xy = c.copy()
        every = self.rules.frame_every_m
        if _goal is not None:
            g = geo.world_to_local([_goal.point], (world.ego.x_m, world.ego.y_m, world.ego.yaw_rad))[0]
            if 0.0 < g[0] <= self.rules.near_goal_m:
                every = self.rules.frame_every_m_near
        if not first and self.travelled_m < every:
            return
        self.travelled_m = 0.0
        self.stats["candidate_frames"] += 1
        self._capture(world, renderer)

    # -- grounding ---------------------------------------------------------------------
    def _accept(self, goal: Goal, pose, cam, labels: np.ndarray, speed_mps: float,
                lane_speed_mps: float) -> Candidate | None:
        r, st = self.rules, self.stats
        gl = geo.world_to_local([goal.point], pose)[0]
        dist = float(np.hypot(*gl))
        if gl[0] < r.min_ahead_m:
            st["behind_or_too_close"] += 1
            return None
        if dist > r.max_distance_m:
            st["too_far"] += 1
            return None
        if dist > r.horizon_s * max(lane_speed_mps, speed_mps) or (
                goal.mode == "stop" and speed_mps ** 2 / (2 * dist) > r.max_stop_decel_mps2):
            st["unreachable"] += 1
            return None
        if not self.drivable.contains(goal.point):
            st["off_drivable"] += 1
            return None
        region = np.round(geo.world_to_local(goal.region, pose), 4)
        mask = goal_mask(cam, region)
        area = np.count_nonzero(mask)
        if area < r.min_mask_frac * cam.width_px * cam.height_px:
            st["mask_too_small"] += 1
            return None
        seen = np.count_nonzero((mask > 0) & (labels < L.CAR))  # ground-level labels come before the objects
        if seen < r.min_visible_share * area or seen < r.min_mask_frac * cam.width_px * cam.height_px:
            st["occluded"] += 1
            return None
        gl = np.round(gl, 4)
        px = goal_pixel(cam, gl)
        u, v = (int(round(x)) if np.isfinite(x) else -1 for x in px)
        if not (0 <= u < cam.width_px and 0 <= v < cam.height_px) or not mask[max(v - 1, 0):v + 2,
                                                                              max(u - 1, 0):u + 2].any():
            st["pixel_outside_mask"] += 1
            return None
        st["accepted"] += 1
        return Candidate((), goal, gl, mask, px, dist)

    def _ground(self, step, ego: EgoOnMap, vehicles):
        try:
            return ground(AtomicCommand(*step), self.assets.scene, ego, vehicles)
        except CommandError:
            return None

    def _candidates(self, world, pose, cam, labels, vehicles) -> dict[tuple, Candidate]:
        p = world.ego_params
        ego = EgoOnMap(world.ego_lane, world.ego_lane_pos_m, list(world.route), p.length_m, p.width_m)
        speed = world.ego.speed_mps
        lane_speed = self.assets.netmap.lanes[world.ego_lane].speed_mps
        out = {}
        for step in LANE_STEPS + OBJECT_STEPS + [FOLLOW_STEP]:
            goal = self._ground(step, ego, vehicles)
            if goal is None:
                continue
            self.stats["grounded"] += 1
            cand = self._accept(goal, pose, cam, labels, speed, lane_speed)
            if cand is not None:
                cand.steps = (step,)
                out[step] = cand
        return out

    def _then(self, goal: Goal, steps: list, vehicles) -> tuple | None:
        """A step that can follow `goal`: grounded from where that goal leaves the ego."""
        nm = self.assets.netmap
        if goal.lane_id not in nm.lanes or goal.mode == "stop":
            return None
        ego = ego_at_goal(nm, goal)
        for i in self.rng.permutation(len(steps)):
            nxt = self._ground(steps[i], ego, vehicles)
            if nxt is not None:
                return steps[i], nxt
        return None

    @staticmethod
    def _follows(prev: tuple) -> list:
        """Steps that make sense after `prev`: another kind, and no lane change after a lane change or "keep"."""
        lane_change = ("lane_left", "lane_right")
        no_change = prev[0] in lane_change or prev[0] == "keep_lane"  # "don't change lanes, then change lanes"
        return [s for s in OBJECT_STEPS + LANE_STEPS[1:] if s[0] != prev[0] and not (no_change and s[0] in lane_change)]

    def _choose(self, cands: dict[tuple, Candidate], vehicles) -> list[tuple[str, Candidate]]:
        rng, r = self.rng, self.rules
        chosen = []
        # type I and II: a kind first, then one of its groundable variants (sides, targets)
        for ptype, pool in (("I", OBJECT_STEPS), ("II", LANE_STEPS)):
            avail = [s for s in pool if s in cands]
            kinds = sorted({s[0] for s in avail})
            if kinds:
                wk = dict(r.kind_weights)
                w = np.array([wk.get(k, 1.0) for k in kinds])
                kind = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
                opts = [s for s in avail if s[0] == kind]
                chosen.append((ptype, cands[opts[int(rng.integers(len(opts)))]]))
        # type III: follow the lead car, or two or three steps whose first is grounded here
        firsts = [s for s in cands if s != FOLLOW_STEP and cands[s].goal.mode != "stop"]
        options = ([FOLLOW_STEP] if FOLLOW_STEP in cands else []) + firsts
        if options:
            # "keep the lane and then ..." is always possible: try it only after the others
            order = sorted(rng.permutation(len(options)), key=lambda i: options[i] == LANE_STEPS[0])
            for i in order:
                first = options[i]
                if first == FOLLOW_STEP:
                    chosen.append(("III", cands[first]))
                    break
                nxt = self._then(cands[first].goal, self._follows(first), vehicles)
                if nxt is None:
                    continue
                steps = [first, nxt[0]]
                if rng.random() < r.three_step_share:
                    third = self._then(nxt[1], self._follows(nxt[0]), vehicles)
                    if third is not None:
                        steps.append(third[0])
                c = cands[first]
                chosen.append(("III", Candidate(tuple(steps), c.goal, c.goal_ego, c.mask, c.pixel, c.distance_m)))
                break
        keep = [c for c in chosen if c[0] == "I"
                or rng.random() < (r.lane_share if c[0] == "II" else r.composite_share)]
        return keep or chosen[-1:]

    # -- capture -----------------------------------------------------------------------
    def _capture(self, world, renderer) -> None:
        e = world.ego
        pose = (e.x_m, e.y_m, e.yaw_rad)
        # labels are drawn through the camera exactly as stored (rounded), so they redraw identically
        cam = camera_from_dict(camera_to_dict(renderer.cam))
        vehicles = world.vehicles()
        frame = renderer.render(pose, world.road_users(), world.tl_states(), frame_index=world.step_index,
                                with_labels=True)
        cands = self._candidates(world, pose, cam, frame.labels, vehicles)
        chosen = self._choose(cands, vehicles)
        if not chosen:
            self.stats["frames_without_command"] += 1
            return
        snap = world.snapshot()
        ok, jpg = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, 90])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        n = len(self.frames)
        stem = f"drives/{self.spec.name}/f{n:03d}"
        commands, masks = [], []
        for ci, (ptype, c) in enumerate(chosen):
            ph = phrase(c.steps, self.rng, self.spec.split)
            g = c.goal
            region = np.round(geo.world_to_local(g.region, pose), 4)
            okm, png = cv2.imencode(".png", c.mask)
            masks.append(png.tobytes())
            commands.append({
                "text": ph.text, "forms": list(ph.forms), "val_only_wording": ph.val_only, "type": ptype,
                "steps": [{"kind": k, "target": t, "side": s} for k, t, s in c.steps],
                "goal": {"region_ego": region.tolist(), "point_ego": c.goal_ego.tolist(),
                         "heading_rad": round(float(geo.wrap_angle(g.heading_rad - e.yaw_rad)), 4),
                         "pixel": _r(c.pixel, 2), "target_lane": (g.target_lanes or (g.lane_id,))[0],
                         "mode": g.mode, "landmark": g.landmark_id, "speed_limit_mps": float(g.speed_limit_mps),
                         "distance_m": round(c.distance_m, 3)},
                "mask": f"{stem}_c{ci}.png", "mask_area_px": int(np.count_nonzero(c.mask))})
        ego = {k: v for k, v in _rounded(asdict(snap.ego)).items() if k not in ("x_m", "y_m", "yaw_rad")}
        rec = {"schema": SCHEMA_VERSION, "id": f"{self.spec.split}-{self.spec.name}-f{n:03d}",
               "split": self.spec.split, "drive": self.spec.index, "frame": n, "town": self.spec.town,
               "traffic": self.spec.traffic, "look": self.spec.look, "drive_seed": self.spec.seed,
               "drive_command": self.drive_command, "sim_time_s": round(world.sim_time_s, 3),
               "step": world.step_index, "image": f"{stem}.jpg", "camera": camera_to_dict(cam), "ego": ego,
               "ego_world": {"x_m": round(e.x_m, 4), "y_m": round(e.y_m, 4), "yaw_rad": round(e.yaw_rad, 6)},
               "lanes": {"ego": _lane(snap.ego_lane), "left": [_lane(l) for l in snap.left_lanes],
                         "right": [_lane(l) for l in snap.right_lanes],
                         "road_left_m": round(snap.road_left_m, 3), "road_right_m": round(snap.road_right_m, 3)},
               "obstacles": [_rounded(asdict(o)) for o in snap.obstacles],
               "landmarks": [{"id": lm.id, "kind": lm.kind, "x_m": round(lm.x_m, 3), "y_m": round(lm.y_m, 3),
                              "footprint": _r(lm.footprint, 3)} for lm in snap.landmarks if _visible(cam, lm)],
               "commands": commands}
        self.frames.append((rec, jpg.tobytes(), masks))


def _visible(cam, lm) -> bool:
    px = ground_polygon_pixels(cam, lm.footprint)
    if px is None:
        return False
    lo, hi = px.min(0), px.max(0)
    return bool(hi[0] >= 0 and lo[0] < cam.width_px and hi[1] >= 0 and lo[1] < cam.height_px)


def record_drive(spec: DriveSpec, assets: TownAssets, rules: LabelRules = LabelRules(),
                 max_sim_s: float = 40.0) -> DriveRecord:
    """Drive once with the oracle; try the drive commands in a seeded order until one can be set up."""
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 7]))
    out = DriveRecord(spec)
    stats_total: dict = {}
    w = np.asarray(DRIVE_WEIGHTS, float)
    for attempt, i in enumerate(rng.choice(len(DRIVE_COMMANDS), size=4, replace=False, p=w / w.sum())):
        command = DRIVE_COMMANDS[i]
        rec = Recorder(spec, assets, rules, np.random.default_rng(np.random.SeedSequence([spec.seed, 11, attempt])),
                       command)
        cfg = EpisodeConfig(town=spec.town, net=spec.net or None, additional=spec.additional,
                            net_name=spec.town if spec.net else "", command=command, traffic=spec.traffic, weather=spec.look,
                            seed=int(spec.seed + 1000003 * attempt) % (2**31 - 1), width_px=spec.width_px,
                            height_px=spec.height_px, max_sim_s=max_sim_s, run_id=f"ds-{spec.split}-{spec.name}",
                            strip_frames=0, strip_every_s=1e9)
        result = run_episode(cfg, InProcTransport(OracleAgent()), assets, on_step=rec, agent_name="oracle")
        for k, v in rec.stats.items():
            stats_total[k] = stats_total.get(k, 0) + v
        if result.termination == "step_ungroundable" and not result.sim_seconds:
            continue  # this town cannot set up that command: the next one
        out.command, out.termination = command, result.termination
        out.kept = result.termination not in ("collision", "error", "agent_timeout") and not result.offroad
        out.frames = rec.frames if out.kept else []
        break
    out.stats = stats_total
    return out
