"""What an episode keeps of each step for its metrics and pictures (never written to result.json)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class StripFrame:
    """A frame kept for the camera strip: the image where one was drawn for the agent, else what it
    takes to draw it later (the road users and signal states of its step), so that an episode whose
    pictures are never written never draws them."""

    step: int
    pose: tuple  # the ego's rear axle (x_m, y_m, yaw_rad)
    image: np.ndarray | None = None
    users: list = field(default_factory=list)
    tl_states: dict = field(default_factory=dict)

    def draw(self, renderer) -> np.ndarray:
        """The frame's image (drawn now if it was not then, exactly as it would have been)."""
        if self.image is not None:
            return self.image
        return renderer.render(self.pose, self.users, self.tl_states, frame_index=self.step, with_labels=False).image


@dataclass
class EpisodeTrace:
    t_s: list = field(default_factory=list)
    xy: list = field(default_factory=list)  # body centre, world
    yaw: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    frames: list = field(default_factory=list)  # StripFrame of the strip's steps: masks are drawn when needed
    plans: list = field(default_factory=list)  # world xy of each plan
    predicted: dict = field(default_factory=dict)  # observation step -> (goal mask PNG, goal x, y in its ego frame)
    vehicles: list = field(default_factory=list)  # the other vehicles at the end
