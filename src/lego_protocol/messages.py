"""The data that crosses process boundaries. Decoding is strict: see `lego_protocol.codec`.

The published schema of all of it is docs/protocol.md and docs/protocol.schema.json
(`lego_protocol.schema`); every message travels with `PROTOCOL_VERSION` and one of another
version is rejected on arrival.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lego_protocol.camera import CameraModel
from lego_protocol.snapshot import PTS, VEC, Snapshot

# 2: Plan.turn; 3: Observation.track, Snapshot.next_turn; 4: the envelope says protocol_version,
# Status carries what the agent declares (agent, track, reads_goal_hint); 5: Plan.method;
# 6: Snapshot.crossings; 7: LaneLine.ends
PROTOCOL_VERSION = 7
# the horizon the built-in agents plan over, the shipped models were trained for and the Gymnasium
# env's trajectory actions span (the paper's 6 s); the simulator tracks a plan of any length
PLAN_HORIZON_S = 6.0
IMAGE_ENCODINGS = ("jpeg", "raw", "none")  # "none": the agent said it reads no frames
TURNS = ("", "left", "right", "straight")


@dataclass
class GoalHint:
    """The true goal, handed to oracle agents (and used by training), in the ego frame."""

    x_m: float  # where the ego's body centre should end up
    y_m: float
    heading_rad: float
    mode: str  # "stop", "pass" or "slow"
    speed_limit_mps: float
    region: np.ndarray = field(metadata=PTS)  # the goal region's polygon, ego frame


@dataclass
class Observation:
    """What the simulator sends the agent at each agent step; the agent answers with a Plan."""

    run_id: str  # the run this belongs to (1-64 letters, digits, '-', '_')
    step: int  # the simulation step (0.1 s each); the Plan answering it carries the same
    sim_time_s: float
    command: str  # the driver's words
    atomic_command: str  # the atomic step being executed (kind[:target[:side]])
    camera: CameraModel  # the model of the camera that took `image`
    image_encoding: str  # "jpeg", "raw" (H x W x 3 uint8, BGR) or "none" (image is empty)
    image: bytes  # the front-camera frame, encoded as `image_encoding` says
    snapshot: Snapshot  # the world around the ego in its frame, as much as `track` gives
    goal_hint: GoalHint | None = None  # the true goal, only for agents that read it (never learned ones)
    # what the snapshot holds (lego_protocol.tracks): "sensors", "map" or "privileged"; the rest is stripped
    track: str = "privileged"


@dataclass
class Plan:
    """A trajectory of the rear axle in the ego frame of the observation it answers."""

    run_id: str
    step: int  # the observation's step
    t_s: np.ndarray = field(metadata=VEC)  # seconds after the observation
    x_m: np.ndarray = field(metadata=VEC)  # the rear axle's path, ego frame of the observation
    y_m: np.ndarray = field(metadata=VEC)
    speed_mps: np.ndarray = field(metadata=VEC)  # the speed to hold at each point
    goal_x_m: float = 0.0  # where the agent thinks the goal is (ego frame), for the record
    goal_y_m: float = 0.0
    stops: bool = False  # the trajectory ends at rest
    mask: bytes = b""  # optional predicted goal mask, PNG
    agent: str = ""  # the agent's name
    compute_ms: float = 0.0  # how long the agent thought (the sender fills it in)
    # which way to go at the next junction, for an agent that is given no route (the learned one):
    # "left", "right", "straight", or "" (keep the route as it is)
    turn: str = ""
    # how the agent made this plan, for the record (lego_drive's: "rules" the oracle's, "optimizer",
    # "neural" the NeuralPlanner's, "two_piece" optimized to end at a pass goal first (a lane change,
    # or a goal the trajectory would have crossed to its side), "braking" the oracle's braking profile
    # near a stop, "yield" the oracle's plan where the trajectory came too near a person, "hold"
    # standing still); "" when it does not say
    method: str = ""


@dataclass
class EpisodeEvent:
    """Something that happened in the episode, as the simulator judged it."""

    run_id: str
    step: int
    sim_time_s: float
    # started, collision, offroad, wrong_way, red_light, blocked, step_done, terminated, ... (open:
    # a reader ignores kinds it does not know)
    kind: str
    detail: str = ""  # e.g. what was hit, or the termination


@dataclass
class Status:
    """Each side says it is ready, running or done; the agent's "ready" declares what it reads."""

    run_id: str
    sender: str  # "sim" or "agent"
    state: str  # "ready", "running", "done"
    detail: str = ""  # why, for "done"
    wants_frames: bool = True  # an agent that plans without the camera lets the simulator skip rendering
    # what the agent declares in its "ready" status (a remote simulator knows it from nothing else):
    agent: str = ""  # its name
    track: str = ""  # the observation track it reads (lego_protocol.tracks); "" = not said
    reads_goal_hint: bool = False  # False: a learned agent, given no goal hint


@dataclass
class Progress:
    """How a run (one episode or a suite) is going, at most twice a second, for live monitors."""

    run_id: str
    episode_id: str = ""  # the episode under way ("" for a suite-level update)
    sim_time_s: float = 0.0
    speed_mps: float = 0.0
    goal_distance_m: float = -1.0  # -1: no goal yet
    replans: int = 0
    real_time_factor: float = 0.0  # sim seconds per wall second in this episode so far
    state: str = "running"  # "running", "finished" (an episode ended), "done" (the run ended)
    termination: str = ""
    episodes_done: int = 0
    episodes_total: int = 0
    successes: int = 0
