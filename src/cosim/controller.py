"""The paper's "default controller": pure pursuit for steering, a speed PID, on a kinematic bicycle.

A plan is a time-stamped path of the rear axle in the world frame. The controller is
stateless between plans except for the PID integrator and the actual steering angle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sumo_scenarios import geometry as geo


@dataclass
class WorldPlan:
    """A plan converted to world coordinates at the time it was received."""

    t_s: np.ndarray  # absolute sim times
    xy: np.ndarray  # (N, 2) rear-axle path, m
    speed_mps: np.ndarray
    stops: bool  # ends at rest (a stop or park goal)

    def __post_init__(self) -> None:
        self.path = geo.dedupe(self.xy)  # the geometry the follower needs, computed once per plan
        self.s_path = geo.cumulative_length(self.path) if len(self.path) >= 2 else np.zeros(1)
        self.a_ref = np.diff(self.speed_mps) / np.diff(self.t_s)


@dataclass
class ControllerGains:
    lookahead_min_m: float = 3.0
    lookahead_gain_s: float = 0.8
    kp: float = 2.0
    ki: float = 0.1
    preview_s: float = 0.3
    stop_decel_mps2: float = 2.0


class TrackingController:
    def __init__(self, wheelbase_m: float, max_steer_rad: float, max_steer_rate_radps: float,
                 max_accel_mps2: float, max_decel_mps2: float, gains: ControllerGains = ControllerGains()):
        self.L = wheelbase_m
        self.max_steer = max_steer_rad
        self.max_steer_rate = max_steer_rate_radps
        self.max_accel = max_accel_mps2
        self.max_decel = max_decel_mps2
        self.g = gains
        self._integral = 0.0

    def reset(self) -> None:
        self._integral = 0.0

    def command(self, x: float, y: float, yaw: float, v: float, steer: float, plan: WorldPlan,
                now_s: float, dt: float) -> tuple[float, float]:
        """(acceleration m/s², steering angle rad) to follow `plan` from the given state."""
        path, s_path = plan.path, plan.s_path
        if len(path) < 2 or s_path[-1] < 0.05:
            self._integral = 0.0  # a plan that stays put: brake, keep the wheel
            return -self.max_decel, steer
        s_me, _ = geo.project(path, [(x, y)])
        ld = max(self.g.lookahead_min_m, self.g.lookahead_gain_s * v)
        target, _ = geo.interpolate(path, [s_me[0] + ld])
        dx, dy = target[0] - np.array([x, y])
        alpha = math.atan2(dy, dx) - yaw
        want = math.atan2(2.0 * self.L * math.sin(alpha), max(math.hypot(dx, dy), 1e-3))
        want = float(np.clip(want, -self.max_steer, self.max_steer))
        dmax = self.max_steer_rate * dt
        steer_out = float(np.clip(want, steer - dmax, steer + dmax))

        tp = now_s + self.g.preview_s
        v_ref = float(np.interp(tp, plan.t_s, plan.speed_mps))
        a_ff = float(np.interp(tp, plan.t_s[1:], plan.a_ref))
        if plan.stops:
            # position feedback near the end, so a time lag does not overshoot the stop
            remaining = max(s_path[-1] - s_me[0] - 0.1, 0.0)
            v_stop = math.sqrt(2.0 * self.g.stop_decel_mps2 * remaining)
            if v_stop < v_ref:
                v_ref, a_ff = v_stop, -min(v * v / (2 * max(remaining, 0.05)), self.max_decel)
        err = v_ref - v
        self._integral = float(np.clip(self._integral + err * dt, -2.0, 2.0))
        a = a_ff + self.g.kp * err + self.g.ki * self._integral
        if v_ref < 0.05 and v < 0.3:
            a, self._integral = -self.max_decel, 0.0  # hold at rest
        return float(np.clip(a, -self.max_decel, self.max_accel)), steer_out


def bicycle_step(x: float, y: float, yaw: float, v: float, accel: float, steer: float, wheelbase_m: float,
                 dt: float, max_speed_mps: float) -> tuple[float, float, float, float]:
    """One explicit step of the kinematic bicycle about the rear axle; speed never goes negative."""
    v_new = float(np.clip(v + accel * dt, 0.0, max_speed_mps))
    v_mid = 0.5 * (v + v_new)
    yaw_new = yaw + v_mid / wheelbase_m * math.tan(steer) * dt
    yaw_mid = 0.5 * (yaw + yaw_new)
    return (x + v_mid * math.cos(yaw_mid) * dt, y + v_mid * math.sin(yaw_mid) * dt,
            float(geo.wrap_angle(yaw_new)), v_new)
