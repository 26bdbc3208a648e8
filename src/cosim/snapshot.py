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
    x_m: float  # world pose of the rear axle
    y_m: float
    yaw_rad: float
    speed_mps: float
    accel_mps2: float
    steer_rad: float
    length_m: float
    width_m: float
    wheelbase_m: float
    rear_overhang_m: float
    lane_id: str

    @property
    def centre_offset_m(self) -> float:
        """Distance from the rear axle forward to the geometric centre of the body."""
        return self.length_m / 2.0 - self.rear_overhang_m


@dataclass
class LaneLine:
    lane_id: str
    centre: np.ndarray = field(metadata=PTS)
    s_m: np.ndarray = field(metadata=VEC)
    width_m: float = 3.2


@dataclass
class Obstacle:
    id: str
    cls: str  # car, van, bus, bike
    x_m: float  # centre of the body
    y_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float
    length_m: float
    width_m: float
    parked: bool


@dataclass
class Landmark:
    id: str
    kind: str  # bus_stop, parking_area, food_stall, gas_station, cafe
    x_m: float
    y_m: float
    footprint: np.ndarray = field(metadata=PTS)


@dataclass
class TrafficLightAhead:
    tl_id: str
    distance_m: float  # from the ego's front bumper to the stop line
    state: str  # "r", "y", "g" (SUMO's G/g both "g")


@dataclass
class Snapshot:
    step: int
    sim_time_s: float
    ego: EgoState
    ego_lane: LaneLine
    left_lanes: list[LaneLine]
    right_lanes: list[LaneLine]
    road_left_m: float  # lateral bounds of the drivable road, offsets from the ego lane centre
    road_right_m: float
    obstacles: list[Obstacle]
    landmarks: list[Landmark]
    traffic_lights: list[TrafficLightAhead]
    # which way the ego's route goes at the next junction that offers a choice ("left", "right",
    # "straight"; "" for none, and always "" for an agent that chooses its own way with Plan.turn)
    next_turn: str = ""
