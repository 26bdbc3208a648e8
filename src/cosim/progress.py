"""What a live monitor sees of an episode: a `Progress` at most every `every_s` wall seconds.

The tap hangs on the episode's `on_observation` and `on_step` hooks; between updates it costs
one clock read per step, so an episode nobody watches runs as fast as one without it.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from lego_protocol.messages import Progress

PROGRESS_EVERY_S = 0.5  # <= 2 Hz


class ProgressTap:
    def __init__(self, run_id: str, episode_id: str, emit: Callable[[Progress], None],
                 every_s: float = PROGRESS_EVERY_S, clock=time.monotonic):
        self.run_id, self.episode_id, self.emit = run_id, episode_id, emit
        self.every_s, self.clock = every_s, clock
        self.replans = 0
        self._t0 = self._next = 0.0
        self._sim0: float | None = None

    def observation(self, obs) -> None:
        self.replans += 1

    def step(self, world, renderer=None, goal=None) -> None:
        now = self.clock()
        t = world.sim_time_s
        if self._sim0 is None:  # the loop's first step: the real-time factor counts from here; the
            self._sim0, self._t0 = t, now  # first update comes a moment later, with a factor to show
            self._next = now + min(self.every_s, 0.1)
            return
        if now < self._next:
            return
        self._next = now + self.every_s
        e = world.ego
        dist = -1.0
        if goal is not None:
            dist = float(np.hypot(*(np.asarray(world.ego_centre()) - goal.point)))
        wall = max(now - self._t0, 1e-6)
        self.emit(Progress(self.run_id, self.episode_id, round(t, 2), round(float(e.speed_mps), 2), round(dist, 2),
                           self.replans, round((t - self._sim0) / wall, 2)))
