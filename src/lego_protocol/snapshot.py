"""What the agent knows of the world at one step, all in the ego frame (x forward, y left, m).

The ego frame's origin is the centre of the rear axle. Lines carry `s_m`, the arc length
along the line measured from the ego's projection onto it (negative behind).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PTS = {"dtype": "float64", "shape": (None, 2)}
VEC = {"dtype": "float64", "shape": (None,)}


@dataclass
class EgoState:
    """The ego vehicle: its pose in the world (an ideal odometry), motion and size."""

    x_m: float  # world pose of the rear axle (SUMO's network coordinates)
    y_m: float
    yaw_rad: float  # heading, counter-clockwise from the world's x axis
    speed_mps: float
    accel_mps2: float
    steer_rad: float
    length_m: float
    width_m: float
    wheelbase_m: float
    rear_overhang_m: float  # from the rear axle back to the rear bumper
    lane_id: str  # the SUMO lane it is on ("" on the sensors track)

    @property
    def centre_offset_m(self) -> float:
        """Distance from the rear axle forward to the geometric centre of the body."""
        return self.length_m / 2.0 - self.rear_overhang_m


@dataclass
class LaneLine:
    """A lane's centre line around the ego, ego frame."""

    lane_id: str
    centre: np.ndarray = field(metadata=PTS)  # points (x, y), about 50 m behind to 50 m ahead
    s_m: np.ndarray = field(metadata=VEC)  # arc length at each point, 0 at the ego's projection
    width_m: float = 3.2
    # the lane stops at the line's last point with no lane to go on to (a dead end, the net's edge),
    # rather than the line stopping where its window does: an agent with no route must stop there
    ends: bool = False


@dataclass
class Obstacle:
    """Another road user or a parked vehicle near the ego (privileged track only), ego frame."""

    id: str
    cls: str  # car, van, bus, bike, pedestrian
    x_m: float  # centre of the body
    y_m: float
    heading_rad: float  # relative to the ego's heading
    vx_mps: float  # velocity in the ego frame
    vy_mps: float
    length_m: float
    width_m: float
    parked: bool  # stands at the kerb or in a bay and will not move


@dataclass
class Landmark:
    """A place a command can name (privileged track only), ego frame."""

    id: str
    kind: str  # bus_stop, parking_area, food_stall, gas_station, cafe
    x_m: float  # its centre
    y_m: float
    footprint: np.ndarray = field(metadata=PTS)  # its outline


@dataclass
class TrafficLightAhead:
    """The signal the ego's lane meets next (map track and up)."""

    tl_id: str
    distance_m: float  # from the ego's front bumper to the stop line
    state: str  # "r", "y", "g" (SUMO's G/g both "g")


@dataclass
class CrossingAhead:
    """A pedestrian crossing the ego's body meets driving along its lane line (privileged track)."""

    crossing_id: str  # SUMO's crossing edge
    distance_m: float  # how far the ego drives along its lane line before its body touches it (<= 0: on it)
    length_m: float  # how far it drives with its body on it
    people: int  # persons on it, or within 1.5 m of an end walking onto it (cosim.crosswalks)


@dataclass
class Snapshot:
    """What the agent knows of the world at one step. Ego frame: x forward, y left (m), origin at
    the rear axle's centre; lines' `s_m` is arc length from the ego's projection (negative behind)."""

    step: int
    sim_time_s: float
    ego: EgoState
    ego_lane: LaneLine
    left_lanes: list[LaneLine]  # the neighbouring lanes, nearest first
    right_lanes: list[LaneLine]
    road_left_m: float  # lateral bounds of the drivable road, offsets from the ego lane centre
    road_right_m: float
    obstacles: list[Obstacle]  # the nearest five within 50 m (privileged track)
    landmarks: list[Landmark]  # bus stops, parking areas and POIs within 100 m (privileged track)
    traffic_lights: list[TrafficLightAhead]  # map track and up
    # which way the ego's route goes at the next junction that offers a choice ("left", "right",
    # "straight"; "" for none, and always "" for an agent that chooses its own way with Plan.turn)
    next_turn: str = ""
    # the crossings ahead within the lane line, nearest first (privileged track)
    crossings: list[CrossingAhead] = field(default_factory=list)
