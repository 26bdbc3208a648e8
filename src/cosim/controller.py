"""The paper's "default controller": pure pursuit for steering, a speed PID, on a kinematic bicycle.

A plan is a time-stamped path of the rear axle in the world frame. The controller is
stateless between plans except for the PID integrator and the actual steering angle.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from lego_protocol import geometry as geo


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
        # plain Python copies: the per-step follower does scalar work on a few segments only
        self._px = self.path[:, 0].tolist()
        self._py = self.path[:, 1].tolist()
        self._s = self.s_path.tolist()
        self._t = self.t_s.tolist()
        self._v = self.speed_mps.tolist()
        self._a = self.a_ref.tolist()
        self.hint = 0  # index of the segment the vehicle was last projected onto

    def project(self, x: float, y: float) -> float:
        """Arc length of the point's projection, searching forward from the last segment."""
        px, py, s = self._px, self._py, self._s
        best_d, best_s = math.inf, 0.0
        n = len(px) - 1
        i0 = max(self.hint - 1, 0)
        for i in range(i0, n):
            ax, ay = px[i], py[i]
            dx, dy = px[i + 1] - ax, py[i + 1] - ay
            L2 = dx * dx + dy * dy
            u = ((x - ax) * dx + (y - ay) * dy) / L2 if L2 > 0 else 0.0
            lo = -math.inf if i == 0 else 0.0
            hi = math.inf if i == n - 1 else 1.0
            u = min(max(u, lo), hi)
            fx, fy = ax + u * dx - x, ay + u * dy - y
            d = fx * fx + fy * fy
            if d < best_d:
                best_d, best_s, self.hint = d, s[i] + u * (s[i + 1] - s[i]), i
            elif d > best_d + 25.0:
                break  # moving away: the projection is behind us
        return best_s

    def point_at(self, s_query: float) -> tuple[float, float]:
        s, px, py = self._s, self._px, self._py
        if s_query >= s[-1]:
            i = len(s) - 2
        else:
            i = max(bisect.bisect_right(s, s_query) - 1, 0)
        seg = s[i + 1] - s[i]
        u = (s_query - s[i]) / seg if seg > 0 else 0.0
        return px[i] + u * (px[i + 1] - px[i]), py[i] + u * (py[i + 1] - py[i])

    def at_time(self, t: float) -> tuple[float, float]:
        """Planned speed and acceleration at absolute time `t` (held beyond the ends)."""
        ts, v, a = self._t, self._v, self._a
        if t <= ts[0]:
            return v[0], a[0]
        if t >= ts[-1]:
            return v[-1], a[-1]
        i = bisect.bisect_right(ts, t) - 1
        u = (t - ts[i]) / (ts[i + 1] - ts[i])
        return v[i] + u * (v[i + 1] - v[i]), a[min(i, len(a) - 1)]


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
        if len(plan.path) < 2 or plan.s_path[-1] < 0.05:
            self._integral = 0.0  # a plan that stays put: brake, keep the wheel
            return -self.max_decel, steer
        s_me = plan.project(x, y)
        ld = max(self.g.lookahead_min_m, self.g.lookahead_gain_s * v)
        tx, ty = plan.point_at(s_me + ld)
        dx, dy = tx - x, ty - y
        alpha = math.atan2(dy, dx) - yaw
        want = math.atan2(2.0 * self.L * math.sin(alpha), max(math.hypot(dx, dy), 1e-3))
        want = min(max(want, -self.max_steer), self.max_steer)
        dmax = self.max_steer_rate * dt
        steer_out = min(max(want, steer - dmax), steer + dmax)

        v_ref, a_ff = plan.at_time(now_s + self.g.preview_s)
        if plan.stops:
            # position feedback near the end, so a time lag does not overshoot the stop
            remaining = max(plan._s[-1] - s_me - 0.1, 0.0)
            v_stop = math.sqrt(2.0 * self.g.stop_decel_mps2 * remaining)
            if v_stop < v_ref:
                v_ref, a_ff = v_stop, -min(v * v / (2 * max(remaining, 0.05)), self.max_decel)
        err = v_ref - v
        self._integral = min(max(self._integral + err * dt, -2.0), 2.0)
        a = a_ff + self.g.kp * err + self.g.ki * self._integral
        if v_ref < 0.05 and v < 0.3:
            a, self._integral = -self.max_decel, 0.0  # hold at rest
        return float(min(max(a, -self.max_decel), self.max_accel)), float(steer_out)


def bicycle_step(x: float, y: float, yaw: float, v: float, accel: float, steer: float, wheelbase_m: float,
                 dt: float, max_speed_mps: float) -> tuple[float, float, float, float]:
    """One explicit step of the kinematic bicycle about the rear axle; speed never goes negative."""
    v_new = min(max(v + accel * dt, 0.0), max_speed_mps)
    v_mid = 0.5 * (v + v_new)
    yaw_new = yaw + v_mid / wheelbase_m * math.tan(steer) * dt
    yaw_mid = 0.5 * (yaw + yaw_new)
    return (x + v_mid * math.cos(yaw_mid) * dt, y + v_mid * math.sin(yaw_mid) * dt,
            (yaw_new + math.pi) % (2 * math.pi) - math.pi, float(v_new))
