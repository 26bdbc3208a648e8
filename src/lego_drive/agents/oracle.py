"""The oracle agent: drives a smooth path to the true goal it is handed (the goal hint).

Lateral: a quintic d(s) in the ego lane's Frenet frame from the current offset to the goal's.
Longitudinal: a speed profile capped by the lane speed, curvature, a stop at the goal,
the gap to the vehicle ahead, red lights and crossings with people on them, integrated forward
in time over 6 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lego_protocol import geometry as geo
from lego_protocol.messages import PLAN_HORIZON_S, GoalHint, Observation, Plan
from lego_protocol.snapshot import Snapshot
from lego_drive.frenet import FrenetFrame, eval_quintic, quintic

HORIZON_S = PLAN_HORIZON_S
DT_S = 0.1


@dataclass
class OracleConfig:
    cruise_mps: float = 11.0
    accel_mps2: float = 1.5
    decel_mps2: float = 1.8
    lat_accel_mps2: float = 2.0
    min_gap_m: float = 3.0
    standstill_gap_m: float = 0.8  # to a vehicle that is not moving
    headway_s: float = 1.2
    stop_line_margin_m: float = 1.0
    lateral_s_per_mps: float = 2.6  # lateral manoeuvre length per m/s of speed
    lateral_min_m: float = 14.0
    bay_entry_m: float = 11.0  # length of the swerve into a parking bay
    yield_margin_m: float = 2.0
    max_yield_decel_mps2: float = 4.0
    max_brake_mps2: float = 6.0  # the hardest the speed profile ever brakes
    # the lateral path starts along the car's heading, clipped to this angle to the lane (rad)
    max_start_heading_rad: float = 0.6
    # a goal within this of the lane window's end (or beyond) is followed along the lane until seen
    window_end_margin_m: float = 2.0
    # a goal farther than this to the side of the lane line is followed to along the lane until it is
    # beside it (a bay across three lanes and the kerb is 10 m to the side)
    goal_beside_max_m: float = 14.0
    lateral_min_speed_mps: float = 4.0  # the lateral manoeuvre is never shorter than at this speed
    stop_lateral_min_m: float = 4.0  # a stop's lateral move: at least this long, ending this short of the goal
    stop_lateral_lead_m: float = 1.0
    path_length_m: float = 120.0  # the speed profile is planned over this much path, at this spacing
    path_step_m: float = 0.5
    curvature_window_m: float = 2.0
    # a slow-down holds its speed from this far before the goal's body centre to this far past it
    slow_zone_before_m: float = 12.0
    slow_zone_after_m: float = 6.0
    amber_decel_mps2: float = 3.0  # an amber light is stopped for if the car can stop for it at this rate
    light_stop_within_m: float = 30.0  # a light this near that is stopped for makes the plan a stop
    stopped_mps: float = 0.3  # a plan that ends slower than this ends at rest
    moving_mps: float = 0.5  # a vehicle slower than this is standing (no yielding; the standstill gap)
    yield_clearance_m: float = 0.3  # added to the ego's radius in the conflict test
    # a person predicted within this of the car's box is a conflict, plus this per m/s the car then drives
    person_clearance_m: float = 0.3
    person_clearance_s: float = 0.1
    person_pass_min_mps: float = 1.5  # a person the car could pass no faster than this is stopped for
    # a plan may take effect this late (the loop's latency): people are kept clear of the car on time and late
    person_lag_s: float = 0.5
    ahead_min_m: float = 0.5  # a vehicle this far ahead along the path or more can lead the car
    leader_lateral_margin_m: float = 0.4  # ... if it is within half the two widths and this of the path
    crossing_margin_m: float = 1.0  # the bumper stops this short of a crossing with people on it
    # a car this slow with its body centre this near a stop goal stands: a controller asked to move it
    # the last half metre crept at 0.1-0.3 m/s for seconds (never standing, so never done) in a bay
    # people walked past
    settle_within_m: float = 1.0
    settle_below_mps: float = 0.5


class OracleAgent:
    name = "oracle"
    track = "privileged"  # lego_protocol.tracks: it reads lanes, lights and obstacles
    reads_goal_hint = True

    def __init__(self, config: OracleConfig | None = None, wants_frames: bool = False):
        self.cfg = config or OracleConfig()
        # it plans from the goal hint and the snapshot; asking for frames anyway measures a camera loop
        self.wants_frames = wants_frames

    def __call__(self, obs: Observation) -> Plan:
        if obs.goal_hint is None:
            raise ValueError("the oracle agent needs a goal hint in the observation")
        return replace(self.plan(obs.snapshot, obs.goal_hint), run_id=obs.run_id, step=obs.step)

    def plan(self, snap: Snapshot, g: GoalHint) -> Plan:
        """The rules' plan from `snap` to the target `g` (ego frame); its run id and step are the caller's."""
        cfg = self.cfg
        ego = snap.ego
        line = snap.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        c_off = ego.centre_offset_m
        # the rear axle target that puts the body centre on the goal
        target = np.array([g.x_m - c_off * math.cos(g.heading_rad), g.y_m - c_off * math.sin(g.heading_rad)])
        (s0,), (d0,) = fr.to_frenet([(0.0, 0.0)])
        (sg,), (dg,) = fr.to_frenet([target])
        rel = float(np.arctan2(np.sin(-fr.heading([s0])[0]), np.cos(fr.heading([s0])[0])))  # ego yaw is 0
        dd0 = math.tan(max(min(rel, cfg.max_start_heading_rad), -cfg.max_start_heading_rad))
        v0 = ego.speed_mps
        faces_back = abs(float(geo.wrap_angle(g.heading_rad - fr.heading([sg])[0]))) > math.pi / 2
        if abs(dg) > cfg.goal_beside_max_m or faces_back:
            # not beside the lane line at all (past an acute corner it projects onto the line's start),
            # or beside it facing the other way: the goal of a turn that comes back along a dual
            # carriageway lies across the median from the lane that leads to it (berlin-a10)
            sg, dg = float(line.s_m[-1]) + cfg.path_length_m, 0.0
        if sg > float(line.s_m[-1]) - cfg.window_end_margin_m:
            dg = 0.0  # the goal lies beyond the lane window: follow the lane until it comes into view
        lat_len = max(cfg.lateral_min_m, cfg.lateral_s_per_mps * max(v0, cfg.lateral_min_speed_mps))
        lat_start = 0.0
        if g.mode == "stop":
            lat_len = min(lat_len, max(sg - s0 - cfg.stop_lateral_lead_m, cfg.stop_lateral_min_m))
            if abs(dg) > line.width_m / 2:  # into a bay beside the lane: leave the lane late
                lat_start = max(sg - s0 - cfg.bay_entry_m, 0.0)
                lat_len = max(sg - s0 - lat_start, cfg.stop_lateral_min_m)
        coeff = quintic(d0, dd0 if lat_start == 0.0 else 0.0, 0.0, dg, lat_len)

        s_grid = s0 + np.arange(0.0, cfg.path_length_m, cfg.path_step_m)
        path = _Path(self, fr, s0, v0, s_grid, coeff, lat_start, lat_len, d0)
        if g.mode == "stop" and v0 < cfg.settle_below_mps and math.hypot(g.x_m - c_off, g.y_m) < cfg.settle_within_m:
            t, _, v, xy = path.drive(np.zeros_like(s_grid))  # all but standing at its stop goal: stand
            stops = True
        else:
            front = ego.length_m - ego.rear_overhang_m
            vmax, stops = self._caps(snap, g, path, sg, front)
            crossings_vmax, crossings_stop = self._crossing_caps(snap, path, vmax)
            t, v, xy, stops = self._yield(snap, path, front, (vmax, stops), (crossings_vmax, stops or crossings_stop))
        return Plan("", 0, t, xy[:, 0].copy(), xy[:, 1].copy(), v, float(g.x_m), float(g.y_m),
                    bool(stops and v[-1] < cfg.stopped_mps), agent=self.name, method="rules")

    def person_conflict(self, snap: Snapshot, plan: Plan) -> float | None:
        """How far along `plan` (m of its path) it first comes nearer a person than these rules allow,
        or None: the check the rules make of their own plans, run on another planner's trajectory (resampled
        to the rules' time grid, whose lag the check counts in steps)."""
        t = np.arange(int(round(HORIZON_S / DT_S)) + 1) * DT_S
        t = t[t <= float(plan.t_s[-1]) + 1e-9]
        xy = path_at(plan, t)
        hit = self._first_conflict(snap, t, geo.cumulative_length(xy), np.interp(t, plan.t_s, plan.speed_mps), xy,
                                   snap.ego.length_m - snap.ego.rear_overhang_m, vehicles=False)
        return None if hit is None else hit[0]

    def person_followed_near(self, snap: Snapshot, plan: Plan) -> bool:
        """Whether a person walking ahead on `plan`'s path is nearer the bumper than these rules follow
        a leader at (`_leader_cap`'s gap): inside it the rules hold the gap at the leader's pace, which
        a smoother planner's speed, re-anchored at the car's every replan, does not. Someone standing
        is not followed but passed or stood for (`person_conflict`, the standstill gap)."""
        cfg, ego = self.cfg, snap.ego
        people = [o for o in snap.obstacles if o.cls == "pedestrian"]
        if not people:
            return False
        line = snap.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        (s0,), _ = fr.to_frenet([(0.0, 0.0)])
        sp, dp = fr.to_frenet(np.column_stack([plan.x_m, plan.y_m]))
        order = np.argsort(sp)
        front = ego.length_m - ego.rear_overhang_m
        return any(v_ob >= cfg.moving_mps and s_back - front - s0 < self._follow_gap(v_ob, ego.speed_mps)
                   for ob, s_back, v_ob in self._leaders(people, ego, fr, s0, sp[order], dp[order]))

    def _caps(self, snap: Snapshot, g: GoalHint, path: "_Path", sg: float, front: float):
        """The speed cap along the path (lane speed, curvature, the goal, the leader, the lights) and
        whether it makes the plan a stop."""
        cfg, s_grid, s0, v0 = self.cfg, path.s_grid, path.s0, path.v0
        vmax = np.full_like(s_grid, cfg.cruise_mps)
        kappa = np.abs(path.fr.curvature(s_grid, cfg.curvature_window_m))
        vmax = np.minimum(vmax, np.sqrt(cfg.lat_accel_mps2 / np.maximum(kappa, 1e-4)))
        stops = g.mode == "stop"
        if stops:
            vmax = np.minimum(vmax, np.sqrt(2 * cfg.decel_mps2 * np.maximum(sg - s_grid, 0.0)))
        if g.mode == "slow":
            zone = sg - snap.ego.centre_offset_m - cfg.slow_zone_before_m
            vmax = np.minimum(vmax, np.sqrt(g.speed_limit_mps**2 + 2 * cfg.decel_mps2 *
                                            np.maximum(zone - s_grid, 0.0)))
            vmax[(s_grid >= zone) & (s_grid <= sg + cfg.slow_zone_after_m)] = min(g.speed_limit_mps, cfg.cruise_mps)
        d_grid = path.lateral(s_grid)
        vmax = np.minimum(vmax, self._leader_cap(snap, path.fr, s_grid, d_grid, s0, front))
        for tl in snap.traffic_lights:
            stop_at = s0 + tl.distance_m - cfg.stop_line_margin_m  # rear axle moves as the bumper does
            if tl.state == "r" or (tl.state == "y" and tl.distance_m > v0**2 / (2 * cfg.amber_decel_mps2)):
                vmax = np.minimum(vmax, np.sqrt(2 * cfg.decel_mps2 * np.maximum(stop_at - s_grid, 0.0)))
                stops = stops or stop_at - s0 < cfg.light_stop_within_m
        return vmax, stops

    def _crossing_caps(self, snap: Snapshot, path: "_Path", vmax):
        """`vmax` capped to wait short of each crossing people are on, and whether that is a stop."""
        cfg, s0, v0 = self.cfg, path.s0, path.v0
        stops = False
        for cr in snap.crossings:
            stop_at = s0 + cr.distance_m - cfg.crossing_margin_m
            if cr.people == 0 or cr.distance_m <= 0.0 or v0 ** 2 / (2 * max(stop_at - s0, 0.1)) > cfg.max_yield_decel_mps2:
                continue  # nobody on it, or the car is on it or too near to stop: it clears the crossing
            vmax = np.minimum(vmax, np.sqrt(2 * cfg.decel_mps2 * np.maximum(stop_at - path.s_grid, 0.0)))
            stops = stops or stop_at - s0 < cfg.light_stop_within_m
        return vmax, stops

    def _yield(self, snap: Snapshot, path: "_Path", front: float, passing, waiting):
        """(t, speed, xy, stops) of the plan that yields to the road users it would meet, from the caps
        that drive over the crossings (`passing`) and those that wait at them (`waiting`)."""
        cfg, s0, v0, s_grid = self.cfg, path.s0, path.v0, path.s_grid
        (vmax, stops), waits_at_crossing = waiting, waiting[0] is not passing[0]
        t, s, v, xy = path.drive(vmax)
        committed = False  # to a vehicle's path: only people are yielded to from then on
        for _ in range(3):  # yield to crossing and oncoming road users the plan would meet
            conflict = self._first_conflict(snap, t, s, v, xy, front, vehicles=not committed)
            if conflict is None:
                break
            s_conflict, person, pass_mps = conflict
            if person and pass_mps >= cfg.person_pass_min_mps:  # beside the path: pass them slowly
                vmax = np.minimum(vmax, np.sqrt(pass_mps ** 2 + 2 * cfg.decel_mps2 *
                                                np.maximum(s_conflict - front - s_grid, 0.0)))
                t, s, v, xy = path.drive(vmax)
                continue
            stop_at = s_conflict - front - cfg.yield_margin_m
            if v0 ** 2 / (2 * max(stop_at - s0, 0.1)) > cfg.max_yield_decel_mps2:
                if person:
                    stop_at = s0  # too late to stop short of a person: the hardest braking there is
                elif waits_at_crossing:
                    # committed to a vehicle's path, waiting for a crosswalk there would stop the car in
                    # it (a left turn across oncoming traffic to a busy crossing): clear it instead
                    (vmax, stops), waits_at_crossing = passing, False
                    t, s, v, xy = path.drive(vmax)
                    continue
                else:  # too late to stop for a vehicle: committing beats braking in the conflict zone
                    committed = True
                    continue
            vmax = np.minimum(vmax, np.sqrt(2 * cfg.decel_mps2 * np.maximum(stop_at - s_grid, 0.0)))
            stops = True
            t, s, v, xy = path.drive(vmax)
        return t, v, xy, stops

    def _integrate(self, s0: float, v0: float, s_grid, vmax):
        """Speeds and positions over the horizon: accelerate up to the cap, never brake harder than
        `max_brake_mps2`."""
        n = int(round(HORIZON_S / DT_S)) + 1
        t = np.arange(n) * DT_S
        s = np.empty(n)
        v = np.empty(n)
        s[0], v[0] = s0, v0
        for i in range(1, n):
            cap = float(np.interp(s[i - 1], s_grid, vmax))
            vi = max(min(v[i - 1] + self.cfg.accel_mps2 * DT_S, cap), v[i - 1] - self.cfg.max_brake_mps2 * DT_S, 0.0)
            v[i] = vi
            s[i] = s[i - 1] + 0.5 * (v[i - 1] + vi) * DT_S
        return t, s, v

    def _first_conflict(self, snap: Snapshot, t, s, v, xy, front: float,
                        vehicles: bool = True) -> tuple[float, bool, float] | None:
        """Path position of the first predicted overlap with a moving road user ahead or crossing, or
        a person standing beside the car (behind its front bumper, `front` m ahead of the rear axle)
        (people only, unless `vehicles`), whether that one is a person, and for a person the speed
        (m/s) at which the car would pass them with its clearance kept (0 for a vehicle)."""
        ego, cfg = snap.ego, self.cfg
        head = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]) + 1e-9)
        fwd = np.stack([np.cos(head), np.sin(head)], axis=1)
        c = xy + ego.centre_offset_m * fwd
        q = ego.length_m / 4
        ego_pts = np.stack([c + q * fwd, c - q * fwd], axis=1)  # (T, 2, 2)
        r_ego = float(np.hypot(q, ego.width_m / 2)) + self.cfg.yield_clearance_m
        best = None
        for ob in snap.obstacles:
            speed = math.hypot(ob.vx_mps, ob.vy_mps)
            standing_beside = ob.cls == "pedestrian" and ob.x_m <= front
            if (speed < self.cfg.moving_mps and not standing_beside) or (ob.x_m < 0.0 and ob.vx_mps > 0.0):
                # parked, or coming up from behind: braking for it only invites a rear-end. A person
                # standing beside the car is kept clear of all the same: a turn sweeps its side over
                # them (one standing ahead is a leader; one waiting at the kerb corner ahead, for
                # the car to clear their crossing, would wait for ever with a car that waits for them)
                continue
            if not vehicles and ob.cls != "pedestrian":
                continue
            oc = np.array([ob.x_m, ob.y_m])[None, :] + t[:, None] * np.array([ob.vx_mps, ob.vy_mps])[None, :]
            if ob.cls == "pedestrian":  # a person is small: their gap to the car's own box, wider with speed
                base = float(np.hypot(ob.length_m, ob.width_m)) / 2 + cfg.person_clearance_m
                late = np.maximum(np.arange(len(t)) - int(round(cfg.person_lag_s / DT_S)), 0)
                gap = np.minimum(geo.gap_to_box(oc, c, fwd, ego.length_m, ego.width_m),
                                 geo.gap_to_box(oc, c[late], fwd[late], ego.length_m, ego.width_m))
                hit = np.flatnonzero(gap < base + cfg.person_clearance_s * v)
                if len(hit) and (best is None or s[hit[0]] < best[0]):
                    # the speed at which the car would pass them with the clearance kept
                    best = (float(s[hit[0]]), True, max(float(gap.min()) - base, 0.0) / cfg.person_clearance_s)
                continue
            ofw = np.array([math.cos(ob.heading_rad), math.sin(ob.heading_rad)])
            oq = ob.length_m / 4
            ob_pts = np.stack([oc + oq * ofw, oc - oq * ofw], axis=1)
            r = r_ego + float(np.hypot(oq, ob.width_m / 2))
            dist = np.linalg.norm(ego_pts[:, :, None, :] - ob_pts[:, None, :, :], axis=3).min(axis=(1, 2))
            hit = np.flatnonzero(dist < r)
            if len(hit) and (best is None or s[hit[0]] < best[0]):
                best = (float(s[hit[0]]), False, 0.0)
        return best

    @staticmethod
    def _lateral(coeff, u, start: float, length: float, d0: float) -> np.ndarray:
        u = np.asarray(u, float)
        return np.where(u < start, d0, eval_quintic(coeff, u - start, length))

    def _leaders(self, obstacles, ego, fr: FrenetFrame, s0: float, s_path, d_path):
        """(obstacle, the s along `fr` of its back, its forward speed) of each of `obstacles` ahead of
        the car and in the way of the path at (`s_path`, `d_path`, increasing s): its centre within
        half the two widths and leader_lateral_margin_m of it, or a corner of its body within half
        the car's width of it (its back is then its nearest corner). A car standing at an angle in a
        junction, waiting to turn, had its centre 2.8 m to the side of the path and its rear corner
        in it, and was driven into; with the margin counted for corners too, the nose of a car
        waiting at the junction's edge stood the car inside the junction, where it was turned into."""
        cfg = self.cfg
        obstacles = list(obstacles)
        if not obstacles:
            return
        # projected together: one projection per obstacle cost more than the rest of the rules' plan
        s_c, d_c = fr.to_frenet([(ob.x_m, ob.y_m) for ob in obstacles])
        ahead = s_c > s0 + cfg.ahead_min_m
        centred = np.abs(d_c - np.interp(s_c, s_path, d_path)) <= (
            (np.array([ob.width_m for ob in obstacles]) + ego.width_m) / 2 + cfg.leader_lateral_margin_m)
        angled = np.flatnonzero(ahead & ~centred)
        cornered, back = np.zeros(len(obstacles), bool), np.zeros(len(obstacles))  # a corner in the way; the nearest's s
        if len(angled):
            corners = np.concatenate([geo.box_corners(obstacles[i].x_m, obstacles[i].y_m, obstacles[i].heading_rad,
                                                      obstacles[i].length_m, obstacles[i].width_m) for i in angled])
            sc, dc = fr.to_frenet(corners)
            off = (dc - np.interp(sc, s_path, d_path)).reshape(-1, 4)  # each corner's side of the path
            cornered[angled] = (off.min(axis=1) <= ego.width_m / 2) & (off.max(axis=1) >= -ego.width_m / 2)
            back[angled] = sc.reshape(-1, 4).min(axis=1)
        for i, ob in enumerate(obstacles):
            if ahead[i] and centred[i]:
                yield ob, float(s_c[i]) - ob.length_m / 2, max(ob.vx_mps, 0.0)
            elif cornered[i]:  # (set only for those ahead)
                yield ob, float(back[i]), max(ob.vx_mps, 0.0)

    def _follow_gap(self, leader_mps: float, ego_mps: float) -> float:
        """The bumper gap kept to a leader: the standstill gap to one standing, a time gap to one moving."""
        cfg = self.cfg
        if leader_mps < cfg.moving_mps:
            return cfg.standstill_gap_m
        return cfg.min_gap_m + cfg.headway_s * min(leader_mps, ego_mps)

    def _leader_cap(self, snap: Snapshot, fr: FrenetFrame, s_grid, d_grid, s0, front) -> np.ndarray:
        cfg, ego = self.cfg, snap.ego
        cap = np.full_like(s_grid, np.inf)
        for ob, s_back, v_ob in self._leaders(snap.obstacles, ego, fr, s0, s_grid, d_grid):
            free = s_back - self._follow_gap(v_ob, ego.speed_mps) - front
            # a leader is followed at its speed once the gap has closed; a person nearer the bumper than
            # the standstill gap is stood for (Berlin's walker, slowing to 0.3 m/s 0.6 m ahead, was
            # followed at their pace into their back)
            near = ob.cls == "pedestrian" and s_back - front - s0 < cfg.standstill_gap_m
            floor = 0.0 if near else v_ob
            cap = np.minimum(cap, np.sqrt(floor**2 + 2 * cfg.decel_mps2 * np.maximum(free - s_grid, 0.0)))
        return cap


def path_at(plan: Plan, t) -> np.ndarray:
    """(x, y) of `plan`'s path at the times `t` (s after its observation), interpolated."""
    return np.column_stack([np.interp(t, plan.t_s, plan.x_m), np.interp(t, plan.t_s, plan.y_m)])


@dataclass
class _Path:
    """The lateral path of one plan and the speed profile's grid: `drive(vmax)` gives the motion."""

    agent: OracleAgent
    fr: FrenetFrame
    s0: float
    v0: float
    s_grid: np.ndarray
    coeff: np.ndarray
    lat_start: float
    lat_len: float
    d0: float

    def lateral(self, s) -> np.ndarray:
        return self.agent._lateral(self.coeff, np.asarray(s) - self.s0, self.lat_start, self.lat_len, self.d0)

    def drive(self, vmax):
        """(t, s, speed, xy) over the horizon under the cap `vmax`."""
        t, s, v = self.agent._integrate(self.s0, self.v0, self.s_grid, vmax)
        xy, _ = self.fr.to_cartesian(s, self.lateral(s))
        return t, s, v, xy
