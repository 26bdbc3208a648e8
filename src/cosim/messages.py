"""The data that crosses process boundaries. Decoding is strict: see `cosim.codec`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.camera import CameraModel
from cosim.snapshot import PTS, VEC, Snapshot

SCHEMA_VERSION = 3  # 2: Plan.turn; 3: Observation.track, Snapshot.next_turn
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
    region: np.ndarray = field(metadata=PTS)


@dataclass
class Observation:
    run_id: str
    step: int
    sim_time_s: float
    command: str  # the driver's words
    atomic_command: str  # the atomic step being executed (kind[:target[:side]])
    camera: CameraModel
    image_encoding: str  # "jpeg", "raw" (H x W x 3 uint8, BGR) or "none" (image is empty)
    image: bytes
    snapshot: Snapshot
    goal_hint: GoalHint | None = None
    # what the snapshot holds (cosim.tracks): "sensors", "map" or "privileged"; the rest is stripped
    track: str = "privileged"


@dataclass
class Plan:
    """A trajectory of the rear axle in the ego frame of the observation it answers."""

    run_id: str
    step: int  # the observation's step
    t_s: np.ndarray = field(metadata=VEC)  # seconds after the observation
    x_m: np.ndarray = field(metadata=VEC)
    y_m: np.ndarray = field(metadata=VEC)
    speed_mps: np.ndarray = field(metadata=VEC)
    goal_x_m: float = 0.0
    goal_y_m: float = 0.0
    stops: bool = False  # the trajectory ends at rest
    mask: bytes = b""  # optional predicted goal mask, PNG
    agent: str = ""
    compute_ms: float = 0.0
    # which way to go at the next junction, for an agent that is given no route (the learned one):
    # "left", "right", "straight", or "" (keep the route as it is)
    turn: str = ""


@dataclass
class EpisodeEvent:
    run_id: str
    step: int
    sim_time_s: float
    kind: str  # started, replanned, collision, offroad, goal_reached, terminated, ...
    detail: str = ""


@dataclass
class Status:
    run_id: str
    sender: str  # "sim" or "agent"
    state: str  # "ready", "running", "done"
    detail: str = ""
    wants_frames: bool = True  # an agent that plans without the camera lets the simulator skip rendering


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
