"""What an episode keeps of each step for its metrics and pictures (never written to result.json)."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class EpisodeTrace:
    t_s: list = field(default_factory=list)
    xy: list = field(default_factory=list)  # body centre, world
    yaw: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    frames: list = field(default_factory=list)  # (step, image, ego pose): masks are drawn when needed
    plans: list = field(default_factory=list)  # world xy of each plan
    predicted: dict = field(default_factory=dict)  # observation step -> (goal mask PNG, goal x, y in its ego frame)
    vehicles: list = field(default_factory=list)  # the other vehicles at the end
