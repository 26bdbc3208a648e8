"""A Gymnasium env over the same world, renderer and controller as the closed loop.

    import gymnasium, cosim.gym_env  # registers LegoDrive-v0
    env = gymnasium.make("LegoDrive-v0", town="grid", command="Stop at the bus stop")
    # or, importing for you: gymnasium.make("cosim.gym_env:LegoDrive-v0", ...)

One env step is one replan interval (0.5 s, five simulation steps). The observation is the
front camera and a state vector; the action is a goal point in the ego frame and a speed
(`action="goal"`: the env draws a smooth path there, as a planner would), a trajectory of
12 ego-frame waypoints over 6 s (`action="trajectory"`), or a `lego_protocol.Plan`
(`action="plan"`), the answer of any agent to the `Observation` the env puts in
`info["observation"]`, exactly as the closed loop would send it on `track`:

    agent = lego_drive.agents.make_agent("examples.lane_keeper:make")  # any name or import path
    env = gymnasium.make("LegoDrive-v0", action="plan", track=agent.track, command="Keep the lane")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(agent(info["observation"]))

The goal hint goes into the state (and the Observation) only with `privileged=True`.

Reward per step: metres of progress toward the goal x 0.1, minus 0.05 per second off the road,
and on termination +10 for success, -10 for a collision. The env starts and steps the same
`cosim.episode.Episode` as the closed loop, with the same checks (`cosim.checks`): success is the
loop's own judgement (a stop reached after leaving the road ends as "reached_offroad"), a
blocked ego ends the episode, and `info` carries the step's events (red lights run, wrong way)
and the episode's infractions so far.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cosim.controller import WorldPlan
from cosim.episode import Episode, EpisodeConfig, TownAssets, plan_to_world
from cosim.judge import DONE, REACHED_OFFROAD
from cosim.world import STEP_S
from lego_protocol import geometry as geo
from lego_protocol.commands import parse_steps
from lego_protocol.messages import PLAN_HORIZON_S, Plan
from lego_protocol.tracks import TRACKS

# libsumo runs one simulation per process: the env that resets last holds it, and an env it displaced
# says so when stepped (run several envs with gymnasium's AsyncVectorEnv: one process each)
_holder: list = []

N_OBSTACLES = 5
OBSTACLE_FEATURES = 6  # x, y, vx, vy (ego frame), length, width; zeros where none
STATE_SIZE = 4 + N_OBSTACLES * OBSTACLE_FEATURES + 3  # speed, accel, steer, lateral offset | obstacles | goal
WAYPOINTS = 12
ACTIONS = ("goal", "trajectory", "plan")
HORIZON_S = PLAN_HORIZON_S


class PlanSpace(spaces.Space):
    """Actions that are `lego_protocol.Plan`s: what an agent answers an Observation with."""

    def contains(self, x) -> bool:
        return isinstance(x, Plan) and len(x.t_s) >= 2

    def sample(self, mask=None, probability=None) -> Plan:
        t = np.linspace(0.0, HORIZON_S, 13)
        return Plan("gym", 0, t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), stops=True)


class LegoDriveEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, town: str = "grid", command: str = "Stop at the bus stop", traffic: str = "light",
                 weather: str = "day", net: str | None = None, additional: tuple = (), width_px: int = 160,
                 height_px: int = 120, action: str = "goal", privileged: bool = False, max_sim_s: float = 60.0,
                 replan_every_s: float = 0.5, render_mode: str | None = None, track: str = "privileged"):
        if action not in ACTIONS:
            raise ValueError(f"action={action!r}: expected one of {', '.join(ACTIONS)}")
        if track not in TRACKS:
            raise ValueError(f"track={track!r}: expected one of {', '.join(TRACKS)}")
        steps = parse_steps(command)
        if len(steps) != 1:
            raise ValueError(f"LegoDrive-v0 takes one atomic command, not {len(steps)} steps: {command!r}")
        self.command, self.cmd = command, steps[0]
        self.cfg = EpisodeConfig(town=town, net=net, additional=tuple(additional), command=command, traffic=traffic,
                                 weather=weather, width_px=width_px, height_px=height_px, max_sim_s=max_sim_s,
                                 replan_every_s=replan_every_s, run_id="gym", goal_hint=privileged,
                                 track=track, image_encoding="raw").validate()
        self.assets = TownAssets.load(None if net else town, net, tuple(additional))
        self.action_kind, self.privileged, self.render_mode = action, privileged, render_mode
        self.observation_space = spaces.Dict({
            "camera": spaces.Box(0, 255, (height_px, width_px, 3), np.uint8),
            "state": spaces.Box(-np.inf, np.inf, (STATE_SIZE,), np.float32)})
        if action == "goal":  # x, y of the goal point (m, ego frame), speed on the way (m/s)
            self.action_space = spaces.Box(np.array([-5.0, -20.0, 0.0], np.float32),
                                           np.array([60.0, 20.0, 15.0], np.float32))
        elif action == "trajectory":  # (x, y) every 0.5 s for 6 s, ego frame
            self.action_space = spaces.Box(-60.0, 60.0, (WAYPOINTS, 2), np.float32)
        else:
            self.action_space = PlanSpace()
        self._replan = max(int(round(replan_every_s / STEP_S)), 1)
        self.world = self.episode = None
        self._frame = None

    # -- gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.close()
        for other in list(_holder):
            if other is not self:
                other.close()
                other._displaced = True
        _holder[:] = [self]
        self._displaced = False
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        cfg = EpisodeConfig(**{**self.cfg.__dict__, "seed": ep_seed})
        self.episode = Episode.start(cfg, self.assets, [self.cmd])
        self.world, self.goal = self.episode.world, self.episode.goal
        self.plan = None
        self.t0 = self.world.sim_time_s
        self.dist = self._goal_distance()
        obs = self._observe()
        return obs, {"goal_distance_m": self.dist, "seed": ep_seed, **self._message()}

    def step(self, action):
        if self.world is None:
            if getattr(self, "_displaced", False):
                raise RuntimeError("another LegoDrive env reset in this process and took its libsumo simulation "
                                   "(one per process): reset this one again, or use gymnasium.vector.AsyncVectorEnv")
            raise RuntimeError("call reset() first")
        e = self.world.ego
        if self.action_kind == "plan":
            if not self.action_space.contains(action):
                raise ValueError(f"action='plan' takes a lego_protocol.Plan, not {type(action).__name__}")
            self.plan = plan_to_world(action, e, self.world.sim_time_s, action.stops)
        else:
            self.plan = self._to_world_plan(np.asarray(action, np.float64), e)
        reward, terminated, info, events = 0.0, False, {}, []
        for _ in range(self._replan):
            out = self.episode.step(self.plan)
            d = self._goal_distance()
            reward += 0.1 * (self.dist - d)
            self.dist = d
            events += out.events
            if "offroad_s" in out.infractions:
                reward -= 0.05 * STEP_S
            if out.termination == "collision":
                reward -= 10.0
            if out.verdict == DONE:
                reward += 10.0
            if out.termination:
                # as the closed loop judges it; a stop reached after leaving the road is told apart
                terminated = True
                info["termination"] = "reached_offroad" if out.verdict == REACHED_OFFROAD else out.termination
                break
        truncated = not terminated and self.world.sim_time_s - self.t0 >= self.cfg.max_sim_s - 1e-9
        info["goal_distance_m"] = self.dist
        info["success"] = info.get("termination") == "goal_reached"
        info["events"], info["infractions"] = events, self.episode.infractions.to_dict()
        obs = self._observe()
        return obs, float(reward), terminated, truncated, {**info, **self._message()}

    def render(self):
        if self.render_mode == "rgb_array" and self._frame is not None:
            return self._frame[..., ::-1].copy()  # BGR -> RGB
        return None

    def close(self):
        if self.episode is not None:
            self.episode.close()
            self.world = self.episode = None
        if self in _holder:
            _holder.remove(self)

    # -- internals -----------------------------------------------------------------------------------
    def _goal_distance(self) -> float:
        return float(np.hypot(*(self.world.ego_centre() - self.goal.point)))

    def _message(self) -> dict:
        """{"observation": the protocol Observation of now} for action="plan", else nothing."""
        if self.action_kind != "plan":
            return {}
        return {"observation": self.episode.observe(self._snap, self._frame, self.cfg.track)}

    def _observe(self) -> dict:
        w, e = self.world, self.world.ego
        pose = (e.x_m, e.y_m, e.yaw_rad)
        frame = self.episode.render()
        self._frame = frame.image
        snap = self._snap = w.snapshot()
        state = np.zeros(STATE_SIZE, np.float32)
        line = snap.ego_lane
        _, d = geo.project(line.centre, [(0.0, 0.0)]) if len(line.centre) >= 2 else (None, [0.0])
        state[:4] = (e.speed_mps, e.accel_mps2, e.steer_rad, float(d[0]))
        for i, ob in enumerate(snap.obstacles[:N_OBSTACLES]):
            k = 4 + i * OBSTACLE_FEATURES
            state[k:k + OBSTACLE_FEATURES] = (ob.x_m, ob.y_m, ob.vx_mps, ob.vy_mps, ob.length_m, ob.width_m)
        if self.privileged:
            g = geo.world_to_local([self.goal.point], pose)[0]
            state[-3:] = (g[0], g[1], geo.wrap_angle(self.goal.heading_rad - e.yaw_rad))
        return {"camera": np.ascontiguousarray(frame.image[..., ::-1]), "state": state}

    def _to_world_plan(self, action: np.ndarray, e) -> WorldPlan:
        t = np.linspace(0.0, HORIZON_S, 31)
        if self.action_kind == "goal":
            gx, gy, speed = float(action[0]), float(action[1]), float(action[2])
            d = max(math.hypot(gx, gy), 1e-3)
            # a cubic Bezier leaving along the ego's heading and arriving parallel to it (a lane change's shape)
            u = np.linspace(0.0, 1.0, 31)[:, None]
            P = np.array([[0.0, 0.0], [d / 3, 0.0], [gx - d / 3, gy], [gx, gy]])
            path = ((1 - u) ** 3 * P[0] + 3 * (1 - u) ** 2 * u * P[1] + 3 * (1 - u) * u ** 2 * P[2] + u ** 3 * P[3])
            stops = speed < 0.5
            seg = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
            s_t = np.minimum(max(speed, 0.0) * t, seg[-1])
            local = np.column_stack([np.interp(s_t, seg, path[:, 0]), np.interp(s_t, seg, path[:, 1])])
            v = np.full_like(t, max(speed, 0.0))
            v[s_t >= seg[-1] - 1e-6] = 0.0
        else:
            tw = np.linspace(0.0, HORIZON_S, WAYPOINTS + 1)
            pts = np.vstack([[0.0, 0.0], action.reshape(WAYPOINTS, 2)])
            local = np.column_stack([np.interp(t, tw, pts[:, 0]), np.interp(t, tw, pts[:, 1])])
            v = np.r_[np.hypot(*np.diff(local, axis=0).T) / np.diff(t), 0.0]
            stops = v[-2] < 0.3
        xy = geo.local_to_world(local, (e.x_m, e.y_m, e.yaw_rad))
        return WorldPlan(self.world.sim_time_s + t, xy, v, stops)


gym.register(id="LegoDrive-v0", entry_point="cosim.gym_env:LegoDriveEnv", max_episode_steps=240)
