"""One libsumo simulation with an externally driven ego vehicle, read out as ego-frame Snapshots.

libsumo holds one simulation per process: a `World` refuses to start while another is
loaded, and `close()` frees it for the next episode. Parallel episodes are processes.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.crosswalks import CrossingBox, crossing_boxes
from cosim.route import pieces_ahead
from cosim.scene import StaticScene
from lego_protocol.snapshot import Snapshot
from lego_protocol import geometry as geo
from lego_protocol.ego import EGO_BODY
from sumo_scenarios.demand import VTYPES
from sumo_scenarios.towns import Town

STEP_S = 0.1
EGO_ID = "ego"
PERSON_BOX_M = (0.5, 0.6, 1.75)  # length (front to back), width (shoulders), height of a walking person
SIDEWALK_RANGE_M = 25.0  # people on the sidewalks are listed in the snapshot this near
SPAWN_PERSON_CLEAR_M = 1.0  # nobody walks this near the ego's body when it is put on the road
DEPART_PERSON_CLEAR_M = 3.0  # ... and nobody sets out this near it later (they would appear beside it)


class WorldError(RuntimeError):
    pass


@dataclass(frozen=True)
class EgoParams:
    """The ego's body (lego_protocol.ego) and the limits the simulator drives it within."""

    length_m: float = EGO_BODY.length_m
    width_m: float = EGO_BODY.width_m
    height_m: float = EGO_BODY.height_m
    wheelbase_m: float = EGO_BODY.wheelbase_m
    rear_overhang_m: float = EGO_BODY.rear_overhang_m
    max_steer_rad: float = 0.6
    max_steer_rate_radps: float = 1.2
    max_accel_mps2: float = 3.0
    max_decel_mps2: float = 7.0
    max_speed_mps: float = 25.0

    @property
    def front_m(self) -> float:
        """From the rear axle to the front bumper."""
        return self.length_m - self.rear_overhang_m

    @property
    def centre_m(self) -> float:
        return self.length_m / 2 - self.rear_overhang_m


@dataclass
class VehicleState:
    """A non-ego vehicle in world coordinates (centre of the body)."""

    id: str
    cls: str
    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float
    length_m: float
    width_m: float
    height_m: float
    parked: bool
    road_id: str = ""  # people: the edge they walk on (a sidewalk's, a crossing, a walking area)
    accel_mps2: float = 0.0  # vehicles: SUMO's acceleration in the last step (brake lights)

    def corners(self) -> np.ndarray:
        return geo.box_corners(self.x_m, self.y_m, self.yaw_rad, self.length_m, self.width_m)


@dataclass(frozen=True)  # a new pose per step: the body, its corners and SUMO's range query are cached per pose
class EgoPose:
    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float = 0.0
    accel_mps2: float = 0.0
    steer_rad: float = 0.0


# the static solids near the ego are looked up again after it has moved this far (m)
STATIC_REFRESH_M = 20.0
# the per-step collision tests read the road users within this distance of the ego's front bumper
# (SUMO's position of it): a vehicle's centre within their 15 m, its front within 6 m more (a bus's
# half length), is well inside; a person within their reach of the body (3.4 m) more so
NEAR_EGO_M = 40.0


class World:
    def __init__(self, town: Town, scene: StaticScene, ego: EgoParams = EgoParams(),
                 workdir: Path | None = None):
        import libsumo

        self.sumo = libsumo
        self.town = town
        self.scene = scene
        self.nm = scene.netmap
        self.ego_params = ego
        self.workdir = workdir
        self.step_index = 0
        self.ego: EgoPose | None = None
        self.route: list[str] = []
        self._lane = ""
        self._lane_pos = 0.0
        self._vehicles: list[VehicleState] | None = None
        self._started = False
        self._tmp: tempfile.TemporaryDirectory | None = None
        tc = libsumo.constants
        self._vars = [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED, tc.VAR_STOPSTATE, tc.VAR_ACCELERATION]
        self._person_vars = [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED, tc.VAR_ROAD_ID]
        self._ego_in_net = False
        # (where, heading, ahead, behind) spawn_ego cleared, until the step after it
        self._spawn_clearance: tuple | None = None
        self._stepped_pose: EgoPose | None = None
        self._dims: dict[str, tuple] = {}  # the other vehicles in the net: (class, length, width, height)
        self._walking: set[str] = set()  # the people in the net
        self._persons: list[VehicleState] | None = None
        self._crossing_boxes: list[CrossingBox] | None = None
        # read once per step, as several checks and the read-out ask: libsumo builds its subscription
        # dicts anew on every call, and the ego's SUMO lane does not change between steps
        self._step_cache: dict = {}
        self._centre: tuple = (None, None)  # (the pose it is of, the body centre)
        self._corners: tuple = (None, None)  # (the pose they are of, the body's corners)
        self._static_near: tuple = (None, None)  # (where it was taken, the static solids near it)
        self._prepared: dict[str, geo.PreparedPolyline] = {}
        self._in_road: dict[str, bool] = {}  # edge id -> whether people on it walk where cars drive

    # -- lifecycle --------------------------------------------------------------------
    def start(self, routes_xml: str, seed: int) -> None:
        if self.sumo.simulation.isLoaded():
            raise WorldError("a libsumo simulation is already running in this process; "
                             "close it first (one simulation per process)")
        if self.workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="legodrive-")
            tmp = Path(self._tmp.name)
        else:
            tmp = Path(self.workdir)
            tmp.mkdir(parents=True, exist_ok=True)
        routes = tmp / "routes.rou.xml"
        routes.write_text(routes_xml)
        args = ["sumo", "-n", str(self.town.net_file), "-r", str(routes),
                "--step-length", str(STEP_S), "--seed", str(seed % (2**31)),
                "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
                "--collision.action", "none", "--time-to-teleport", "120",
                "--ignore-route-errors", "true", "--default.speeddev", "0.1"]
        if self.town.additional_files:
            args += ["-a", ",".join(str(a) for a in self.town.additional_files)]
        try:
            self.sumo.start(args)
        except Exception as e:  # libsumo raises its own error type
            raise WorldError(f"SUMO failed to start on {self.town.net_file}: {e}") from e
        self._started = True
        self.sumo.vehicletype.copy("DEFAULT_VEHTYPE", "ego_type")
        p = self.ego_params
        self.sumo.vehicletype.setLength("ego_type", p.length_m)
        self.sumo.vehicletype.setWidth("ego_type", p.width_m)
        self.sumo.vehicletype.setColor("ego_type", (240, 240, 40, 255))

    def close(self) -> None:
        if self._started:
            try:
                self.sumo.close()
            finally:
                self._started = False
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def sim_time_s(self) -> float:
        return self.step_index * STEP_S

    def step(self) -> None:
        if self.ego is not None:
            self._push_ego()
        self._stepped_pose = self.ego  # where SUMO has the ego after this step
        self.sumo.simulationStep()
        self.step_index += 1
        self._vehicles = self._persons = None
        self._track_departed()
        self._step_cache = {}
        if self.ego is not None:
            self._update_ego_lane()

    def warmup(self, seconds: float) -> None:
        for _ in range(int(round(seconds / STEP_S))):
            self.step()

    # -- the ego ------------------------------------------------------------------------
    def spawn_ego(self, lane_id: str, pos_m: float, speed_mps: float, route: list[str],
                  clear_ahead_m: float = 25.0, clear_behind_m: float = 15.0) -> None:
        """Insert the ego on a lane, first removing moving traffic that would overlap it (and, in the
        step it enters the net, the traffic departing there: `_track_departed`)."""
        if lane_id not in self.nm.lanes:
            raise WorldError(f"unknown spawn lane {lane_id!r}")
        (x, y), h = self.nm.point_on_lane(lane_id, pos_m)
        self._clear_around(np.array([x, y]), h, clear_ahead_m, clear_behind_m)
        self._spawn_clearance = (np.array([x, y]), h, clear_ahead_m, clear_behind_m)
        self.route = list(route)
        self.sumo.route.add("ego_route", self.route or [self.nm.lanes[lane_id].edge_id])
        self.sumo.vehicle.add(EGO_ID, "ego_route", typeID="ego_type", depart="now",
                              departLane=str(self.nm.lanes[lane_id].index), departPos=str(max(pos_m, 0.1)),
                              departSpeed=str(speed_mps))
        self.sumo.vehicle.setSpeedMode(EGO_ID, 0)
        self.sumo.vehicle.setLaneChangeMode(EGO_ID, 0)
        p = self.ego_params
        # `pos_m` places the body centre; the pose is the rear axle
        self.ego = EgoPose(x - p.centre_m * math.cos(h), y - p.centre_m * math.sin(h), h, speed_mps)
        self._lane, self._lane_pos = lane_id, pos_m
        self._clear_people_under_ego()
        self._push_ego()
        self._step_cache = {}
        # what is near the ego, every step, from SUMO's own range query: reading every road user's
        # subscription each step cost more than SUMO's step with a hundred people walking
        tc = self.sumo.constants
        self.sumo.vehicle.subscribeContext(EGO_ID, tc.CMD_GET_VEHICLE_VARIABLE, NEAR_EGO_M, self._vars)
        self.sumo.vehicle.subscribeContext(EGO_ID, tc.CMD_GET_PERSON_VARIABLE, NEAR_EGO_M, self._person_vars)

    def set_ego(self, pose: EgoPose) -> None:
        self.ego = pose

    def _push_ego(self) -> None:
        e, p = self.ego, self.ego_params
        fx, fy = e.x_m + p.front_m * math.cos(e.yaw_rad), e.y_m + p.front_m * math.sin(e.yaw_rad)
        self.sumo.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, geo.yaw_to_sumo_angle(e.yaw_rad), keepRoute=2)
        self.sumo.vehicle.setSpeed(EGO_ID, max(e.speed_mps, 0.0))

    def _update_ego_lane(self) -> None:
        """Track the ego along its route; SUMO's own mapping is taken only where it is plausible.

        Inside a junction the internal lanes of different connections overlap, and SUMO maps
        the ego to the nearest one, which need not be the connection the ego is taking.
        """
        sumo_lane = self._sumo_ego_lane()
        cur = self._lane
        cand = sumo_lane if sumo_lane in self.nm.lanes and self.nm.lanes[sumo_lane].allows_car else ""
        ahead = None
        if cand and cand != cur:
            ahead = pieces_ahead(self.nm, cur, self._lane_pos, self.route, 40.0)
            ahead_lanes = {p.lane_id for p in ahead}
            ahead_edges = {self.nm.lanes[l].edge_id for l in ahead_lanes if not l.startswith(":")}
            same_edge = self.nm.lanes[cand].edge_id == self.nm.lanes[cur].edge_id and not cur.startswith(":")
            if not (same_edge or cand in ahead_lanes or (not cand.startswith(":")
                                                         and self.nm.lanes[cand].edge_id in ahead_edges)):
                cand = ""
        lane = cand or cur
        c = self.ego_centre()
        for _ in range(8):  # past the end of the lane: move on along the route
            s, _ = self._prepared_lane(lane).project([(c[0], c[1])])
            if s[0] <= self.nm.lane_arc(lane)[-1] or lane != cur:
                break
            if ahead is None:
                ahead = pieces_ahead(self.nm, cur, self._lane_pos, self.route, 40.0)
            nxt = [p.lane_id for p in ahead if p.lane_id != lane]
            if not nxt:
                break
            lane, cur = nxt[0], nxt[0]
            ahead = pieces_ahead(self.nm, lane, 0.0, self.route, 40.0)
        self._lane = lane
        # a lane position is in SUMO's length, as `route` reads it; the projection is along the shape
        # (ingolstadt: a 51.4 m lane drawn 47.2 m long, read as one, put the stop line 4.2 m further
        # than it was, and the car over it on red)
        self._lane_pos = float(np.clip(s[0] * self.nm.length_per_drawn(lane), 0.0, self.nm.lanes[lane].length_m))

    def _prepared_lane(self, lane_id: str) -> geo.PreparedPolyline:
        """A lane's centre line prepared for projection (once per lane: the ego is projected every step)."""
        if lane_id not in self._prepared:
            self._prepared[lane_id] = geo.PreparedPolyline(self.nm.lanes[lane_id].shape)
        return self._prepared[lane_id]

    @property
    def ego_lane(self) -> str:
        return self._lane

    @property
    def ego_lane_pos_m(self) -> float:
        return self._lane_pos

    def ego_on_lane(self) -> bool:
        return bool(self._sumo_ego_lane())

    def _sumo_ego_lane(self) -> str:
        """The lane SUMO maps the ego to after the last step (asked once per step)."""
        if "lane" not in self._step_cache:
            self._step_cache["lane"] = self.sumo.vehicle.getLaneID(EGO_ID)
        return self._step_cache["lane"]

    def ego_centre(self) -> np.ndarray:
        """The body centre (read-only: computed once per pose, for every check that asks)."""
        e, p = self.ego, self.ego_params
        if self._centre[0] is not e:
            c = np.array([e.x_m + p.centre_m * math.cos(e.yaw_rad), e.y_m + p.centre_m * math.sin(e.yaw_rad)])
            c.flags.writeable = False
            self._centre = (e, c)
        return self._centre[1]

    def ego_corners(self) -> np.ndarray:
        """The body's corners (read-only: computed once per pose)."""
        e = self.ego
        if self._corners[0] is not e:
            c, p = self.ego_centre(), self.ego_params
            corners = geo.box_corners(c[0], c[1], e.yaw_rad, p.length_m, p.width_m)
            corners.flags.writeable = False
            self._corners = (e, corners)
        return self._corners[1]

    # -- other vehicles -----------------------------------------------------------------
    def _track_departed(self) -> None:
        """Note who entered and who left the net in the last step. Their state is read only when asked
        (`vehicles`, `persons`): SUMO evaluating a subscription per road user at every step took as
        long as its own step in medium traffic, and the read-out needs them at the replans only."""
        sim = self.sumo.simulation
        clearance, self._spawn_clearance = self._spawn_clearance, None
        for vid in sim.getDepartedIDList():
            if vid == EGO_ID:
                self._ego_in_net = True  # its context subscription reports from now on
                continue
            try:
                dims = self._vehicle_dims(vid)
                if clearance is not None and _in_clearance(self._vehicle_centre(vid, dims[1]), clearance):
                    # due in the step the ego entered, it was put where the spawn had cleared, before
                    # the ego was there to keep a gap to: departing at full speed 1 m behind the car, it
                    # ran into it 0.4 s in (suburb, light traffic, on `test`)
                    self.sumo.vehicle.remove(vid)
                    continue
                self._dims[vid] = dims
            except self.sumo.TraCIException:
                continue  # departed and already gone (removed or arrived) within the step
        for vid in sim.getArrivedIDList():
            self._dims.pop(vid, None)

        for pid in sim.getDepartedPersonIDList():
            try:
                if self.ego is not None and self._beside_ego(self.sumo.person.getPosition(pid), DEPART_PERSON_CLEAR_M):
                    self.sumo.person.remove(pid)  # SUMO would have them appear at the car's side
                    continue
                self.sumo.person.getRoadID(pid)  # still here (not departed and gone within the step)
                self._walking.add(pid)
            except self.sumo.TraCIException:
                continue
        self._walking.difference_update(sim.getArrivedPersonIDList())

    def _beside_ego(self, xy, margin_m: float) -> bool:
        """Whether a point lies within `margin_m` of the ego's body."""
        fwd = (math.cos(self.ego.yaw_rad), math.sin(self.ego.yaw_rad))
        p = self.ego_params
        return float(geo.gap_to_box([xy], self.ego_centre(), fwd, p.length_m, p.width_m)[0]) < margin_m

    def persons(self) -> list[VehicleState]:
        """Everyone walking, as boxes of a person's size centred where SUMO has them (class "pedestrian")."""
        if self._persons is None:
            results = self._person_results()
            self._persons = [self._person(pid, results[pid]) for pid in sorted(results)]
        return self._persons

    def _person(self, pid: str, r: dict) -> VehicleState:
        tc = self.sumo.constants
        x, y = r[tc.VAR_POSITION]
        return VehicleState(pid, "pedestrian", x, y, geo.sumo_angle_to_yaw(r[tc.VAR_ANGLE]), r[tc.VAR_SPEED],
                            *PERSON_BOX_M, False, r.get(tc.VAR_ROAD_ID, ""))

    def _person_results(self) -> dict:
        """Everyone walking: {id: {variable: value}} as a subscription would give it, read once per step."""
        if "persons" not in self._step_cache:
            self._step_cache["persons"] = self._read(self._walking, self._walking.discard, self._person_row)
        return self._step_cache["persons"]

    def _person_row(self, pid: str, position=None) -> dict:
        p, tc = self.sumo.person, self.sumo.constants
        return {tc.VAR_POSITION: p.getPosition(pid) if position is None else position, tc.VAR_ANGLE: p.getAngle(pid),
                tc.VAR_SPEED: p.getSpeed(pid), tc.VAR_ROAD_ID: p.getRoadID(pid)}

    def _vehicle_results(self) -> dict:
        """The other vehicles: {id: {variable: value}} as a subscription would give it, read once per step."""
        if "vehicles" not in self._step_cache:
            self._step_cache["vehicles"] = self._read(self._dims, self._forget_vehicle, self._vehicle_row)
        return self._step_cache["vehicles"]

    def _vehicle_row(self, vid: str, position=None) -> dict:
        v, tc = self.sumo.vehicle, self.sumo.constants
        return {tc.VAR_POSITION: v.getPosition(vid) if position is None else position, tc.VAR_ANGLE: v.getAngle(vid),
                tc.VAR_SPEED: v.getSpeed(vid), tc.VAR_STOPSTATE: v.getStopState(vid),
                tc.VAR_ACCELERATION: v.getAcceleration(vid)}

    def _forget_vehicle(self, vid: str) -> None:
        self._dims.pop(vid, None)

    def _rows_near(self, kind: str, ids, forget, row, xy, reach_m) -> dict:
        """{id: row}, by id, of those of `ids` whose SUMO position lies within `reach_m(id)` of `xy`,
        each row as `_read` reads it this step. Everyone's position is read, the other variables
        only for those near: the snapshot's need (the renderer still reads everyone in full). From
        the full read where this step has made it."""
        pos = self.sumo.constants.VAR_POSITION
        full = self._step_cache.get(kind)
        if full is not None:
            positions, rows = {i: r[pos] for i, r in full.items()}, full
        else:
            getter = (self.sumo.person if kind == "persons" else self.sumo.vehicle).getPosition
            if kind + "_xy" not in self._step_cache:
                self._step_cache[kind + "_xy"] = self._read(ids, forget, getter)
            positions, rows = self._step_cache[kind + "_xy"], self._step_cache.setdefault(kind + "_rows", {})
        cx, cy = float(xy[0]), float(xy[1])
        near = sorted(i for i, (x, y) in positions.items() if math.hypot(x - cx, y - cy) <= reach_m(i))
        unread = [i for i in near if i not in rows]
        rows.update(self._read(unread, forget, lambda i: row(i, positions[i])))
        for i in unread:
            if i not in rows:  # gone since its position was read
                positions.pop(i)
        return {i: rows[i] for i in near if i in rows}

    def _forget_reads(self, kind: str) -> None:
        """Drop this step's reads of `kind` ("vehicles" or "persons"), full and near, after one was removed."""
        for key in (kind, kind + "_xy", kind + "_rows", "near"):
            self._step_cache.pop(key, None)

    def persons_near(self, xy, radius_m: float) -> list[VehicleState]:
        """The people walking within `radius_m` of `xy` (world m), as `persons()` gives them (by id)."""
        if self._persons is not None:
            return [q for q in self._persons if math.hypot(q.x_m - xy[0], q.y_m - xy[1]) <= radius_m]
        rows = self._rows_near("persons", self._walking, self._walking.discard, self._person_row, xy,
                               lambda _: radius_m)
        return [self._person(pid, r) for pid, r in rows.items()]

    def vehicles_near(self, xy, radius_m: float) -> list[VehicleState]:
        """The other vehicles whose centre lies within `radius_m` of `xy` (world m), as `vehicles()`
        gives them (by id)."""
        if self._vehicles is not None:
            return [v for v in self._vehicles if math.hypot(v.x_m - xy[0], v.y_m - xy[1]) <= radius_m]
        # SUMO gives the front bumper: the centre lies within half a length of it
        rows = self._rows_near("vehicles", self._dims, self._forget_vehicle, self._vehicle_row, xy,
                               lambda vid: radius_m + self._dims[vid][1] / 2)
        near = (self._state(vid, r) for vid, r in rows.items())
        return [v for v in near if v and math.hypot(v.x_m - xy[0], v.y_m - xy[1]) <= radius_m]

    def _read(self, ids, forget, variables) -> dict:
        """`variables(id)` of each of `ids`; one SUMO no longer knows is dropped (`forget(id)`)."""
        out, gone = {}, []
        for i in ids:
            try:
                out[i] = variables(i)
            except self.sumo.TraCIException:
                gone.append(i)
        for i in gone:
            forget(i)
        return out

    def _near_results(self) -> tuple[dict, dict]:
        """(vehicles, people) within `NEAR_EGO_M` of the ego's front, as their subscription results:
        from the ego's context subscription once it is in the net, else from everyone's."""
        if "near" not in self._step_cache:
            near = None
            if self._ego_in_net and self.ego is self._stepped_pose:  # SUMO's range query was about this pose
                tc = self.sumo.constants
                ctx = self.sumo.vehicle.getContextSubscriptionResults(EGO_ID)
                vehicles = {k: r for k, r in ctx.items() if tc.VAR_STOPSTATE in r and k != EGO_ID}
                people = {k: r for k, r in ctx.items() if tc.VAR_ROAD_ID in r}
                if len(vehicles) + len(people) == len(ctx) - (EGO_ID in ctx):  # ids of both kinds never merged
                    near = vehicles, people
            self._step_cache["near"] = near or (self._vehicle_results(), self._person_results())
        return self._step_cache["near"]

    def road_users(self) -> list[VehicleState]:
        """The other vehicles and the people walking: what the snapshot, the renderer and the
        collision test see."""
        return self.vehicles() + self.persons()

    def _vehicle_dims(self, vid: str) -> tuple:
        vt = self.sumo.vehicle.getTypeID(vid)
        if vt in VTYPES:
            _, length, width, height, _, _ = VTYPES[vt]
            return vt, length, width, height
        v = self.sumo.vehicle  # a foreign vehicle type: ask SUMO once
        vclass = v.getVehicleClass(vid)
        cls = "bus" if vclass == "bus" else "bike" if vclass == "bicycle" else "car"
        return cls, v.getLength(vid), v.getWidth(vid), v.getHeight(vid)

    def _state(self, vid: str, r: dict) -> VehicleState | None:
        tc = self.sumo.constants
        dims = self._dims.get(vid)
        if dims is None:
            return None
        cls, length, width, height = dims
        fx, fy = r[tc.VAR_POSITION]
        yaw = geo.sumo_angle_to_yaw(r[tc.VAR_ANGLE])
        return VehicleState(vid, cls, fx - length / 2 * math.cos(yaw), fy - length / 2 * math.sin(yaw),
                            yaw, r[tc.VAR_SPEED], length, width, height, bool(r[tc.VAR_STOPSTATE] & 2),
                            accel_mps2=r.get(tc.VAR_ACCELERATION, 0.0))

    def vehicles(self) -> list[VehicleState]:
        """Every other vehicle (read once per step, when asked)."""
        if self._vehicles is None:
            results = self._vehicle_results()
            self._vehicles = [v for v in (self._state(vid, results[vid]) for vid in sorted(results)) if v]
        return self._vehicles

    def remove_vehicle(self, vid: str) -> None:
        self.sumo.vehicle.remove(vid)
        self._dims.pop(vid, None)
        self._vehicles = None
        self._forget_reads("vehicles")

    def _clear_people_under_ego(self, margin_m: float = SPAWN_PERSON_CLEAR_M) -> None:
        """Take out whoever walks where the ego is put (on a crossing, say): the car would start on them."""
        for person in self._people_on_ego(margin_m):
            self.sumo.person.remove(person.id)
            self._walking.discard(person.id)
            self._persons = None
            self._forget_reads("persons")

    def _vehicle_centre(self, vid: str, length_m: float) -> tuple[float, float]:
        """Where a vehicle's body centre is (SUMO gives its front bumper), as `_state` puts it."""
        (fx, fy), yaw = self.sumo.vehicle.getPosition(vid), geo.sumo_angle_to_yaw(self.sumo.vehicle.getAngle(vid))
        return fx - length_m / 2 * math.cos(yaw), fy - length_m / 2 * math.sin(yaw)

    def _clear_around(self, xy: np.ndarray, heading: float, ahead: float, behind: float) -> None:
        for veh in self.vehicles():
            if not veh.parked and _in_clearance((veh.x_m, veh.y_m), (xy, heading, ahead, behind)):
                self.remove_vehicle(veh.id)

    # -- checks ---------------------------------------------------------------------------
    def _people_on_ego(self, margin_m: float = 0.0) -> list[VehicleState]:
        """The people the ego's body, grown by `margin_m` all round, overlaps."""
        c, p = self.ego_centre(), self.ego_params
        reach = math.hypot(p.length_m / 2 + margin_m, p.width_m / 2 + margin_m) + math.hypot(*PERSON_BOX_M[:2]) / 2
        if self._persons is not None:
            near = [q for q in self._persons if abs(q.x_m - c[0]) < reach and abs(q.y_m - c[1]) < reach]
        else:  # only the people near the car become VehicleStates (in the order persons() has them)
            pos, cx, cy = self.sumo.constants.VAR_POSITION, float(c[0]), float(c[1])
            results = self._near_results()[1]
            near = [self._person(pid, results[pid]) for pid in sorted(
                pid for pid, r in results.items()
                if abs(r[pos][0] - cx) < reach and abs(r[pos][1] - cy) < reach)]
        if not near:
            return []
        mine = geo.box_corners(c[0], c[1], self.ego.yaw_rad, p.length_m + 2 * margin_m, p.width_m + 2 * margin_m)
        return [q for q in near if geo.boxes_overlap(mine, q.corners())]

    def ego_person_hits(self) -> list[str]:
        """Ids of the people the ego's body overlaps."""
        return [p.id for p in self._people_on_ego()]

    def ego_collisions(self) -> list[str]:
        """Ids of vehicles whose body overlaps the ego's (oriented-box test)."""
        c = self.ego_centre()
        pos = self.sumo.constants.VAR_POSITION
        cx, cy = float(c[0]), float(c[1])
        # prefilter on SUMO's front-bumper positions: nothing over 15 m + a bus length away can touch us
        results = self._near_results()[0]
        near = [vid for vid, r in results.items()
                if abs(r[pos][0] - cx) < 30.0 and abs(r[pos][1] - cy) < 30.0]
        if not near:
            return []
        mine = self.ego_corners()
        hits = []
        for vid in sorted(near):
            veh = self._state(vid, results[vid])
            if veh and math.hypot(veh.x_m - cx, veh.y_m - cy) <= 15.0 and geo.boxes_overlap(mine, veh.corners()):
                hits.append(veh.id)
        return hits

    def ego_offroad(self) -> bool:
        """Off every car lane and junction, and not in a parking bay."""
        if self.ego_on_lane():
            return False
        c = self.ego_centre()
        for lm in self.scene.landmarks_near(c, 60.0):
            if lm.kind == "parking_area" and geo.points_in_polygon(geo.offset(lm.footprint, 0.0), [c])[0]:
                return False
        for j in self.nm.junctions.values():
            if len(j.shape) >= 3 and abs(j.x_m - c[0]) < 60 and abs(j.y_m - c[1]) < 60:
                if geo.points_in_polygon(j.shape, [c])[0]:
                    return False
        return True

    def ego_static_hits(self) -> list[str]:
        """What of the static scene the ego's body overlaps (buildings, kiosks, shelters, signal masts),
        as `static:<kind>`."""
        names, corners, centres, radii = self.scene.obstacles()
        if not names:
            return []
        c = self.ego_centre()
        anchor, idx = self._static_near
        if anchor is None or math.hypot(c[0] - anchor[0], c[1] - anchor[1]) > STATIC_REFRESH_M:
            # the solids that can come within reach before the car has moved STATIC_REFRESH_M
            idx = np.flatnonzero(np.hypot(*(centres - c).T) < radii + 4.0 + STATIC_REFRESH_M)
            self._static_near = anchor, idx = c, idx
        near = idx[np.hypot(*(centres[idx] - c).T) < radii[idx] + 4.0]  # 4 m: half the ego's diagonal, and some
        if not len(near):
            return []
        mine = self.ego_corners()
        return [f"static:{names[i]}" for i in near if geo.boxes_overlap(mine, corners[i])]

    def ego_wrong_way(self) -> bool:
        """On a normal lane (as SUMO maps the ego) but heading against it, at more than walking pace."""
        if self.ego.speed_mps < 1.0:
            return False
        lane = self._sumo_ego_lane()
        ln = self.nm.lanes.get(lane)
        if ln is None or ln.function != "normal" or len(ln.shape) < 2:
            return False
        _, h = self._prepared_lane(lane).interpolate([self.sumo.vehicle.getLanePosition(EGO_ID)])
        return abs(geo.wrap_angle(self.ego.yaw_rad - float(h[0]))) > math.pi / 2

    def ego_facing_red(self) -> bool:
        """On a lane whose signal ahead shows red (or yellow) for the ego's way on."""
        lane = self._lane
        if lane.startswith(":"):
            return False
        links = [lk for lk in self.nm.links.get(lane, ()) if lk.tl_id]
        return any(self.tl_state(lk.tl_id, lk.tl_index) != "g" for lk in links)

    def red_light_crossed(self, from_lane: str, to_lane: str) -> str:
        """The traffic light whose red the ego ran by moving from `from_lane` into `to_lane` ("" if none)."""
        for lk in self.nm.links.get(from_lane, ()):
            if lk.tl_id and to_lane in (lk.via_lane, lk.to_lane) and self.tl_state(lk.tl_id, lk.tl_index) == "r":
                return lk.tl_id
        return ""

    def tl_state(self, tl_id: str, index: int) -> str:
        state = self.sumo.trafficlight.getRedYellowGreenState(tl_id)
        ch = state[index] if 0 <= index < len(state) else "G"
        return "g" if ch in "Gg" else "y" if ch in "yY" else "r" if ch in "rRu" else "g"

    def tl_states(self) -> dict:
        """(tl id, link index) -> r/y/g for every traffic light, as the renderer draws them (an
        off or blinking signal draws red)."""
        out = {}
        for tl_id in self.nm.tl_junctions:
            state = self.sumo.trafficlight.getRedYellowGreenState(tl_id)
            for i, ch in enumerate(state):
                out[(tl_id, i)] = "g" if ch in "Gg" else "y" if ch in "yY" else "r"
        return out

    # -- read-out ---------------------------------------------------------------------------
    def snapshot(self, ahead_m: float = 50.0, behind_m: float = 50.0, max_obstacles: int = 5,
                 obstacle_range_m: float = 50.0, landmark_range_m: float = 100.0) -> Snapshot:
        """What the ego's sensors and map give now, in its frame (`cosim.readout`)."""
        from cosim.readout import snapshot

        return snapshot(self, ahead_m, behind_m, max_obstacles, obstacle_range_m, landmark_range_m)

    def crossing_boxes(self) -> list[CrossingBox]:
        """The net's pedestrian crossings as boxes (`cosim.crosswalks`), found once."""
        if self._crossing_boxes is None:
            self._crossing_boxes = crossing_boxes(self.nm)
        return self._crossing_boxes

    def in_road(self, person: VehicleState) -> bool:
        """Whether a person is where cars drive: on a crossing, or on an edge without a sidewalk
        (a property of the edge, worked out once per edge)."""
        road = person.road_id
        if road not in self._in_road:
            lanes = [self.nm.lanes[ln] for ln in self.nm.edges_lanes.get(road, ())]
            # on a normal edge SUMO walks people on its sidewalk when it has one
            self._in_road[road] = any(ln.function == "crossing" for ln in lanes) or (
                any(ln.function == "normal" for ln in lanes) and not any(ln.is_sidewalk for ln in lanes))
        return self._in_road[road]


def _in_clearance(xy, clearance: tuple) -> bool:
    """Whether a point lies in the box `spawn_ego` clears: (centre, heading, ahead m, behind m), 5 m to each side."""
    centre, heading, ahead, behind = clearance
    local = geo.world_to_local([tuple(xy)], (centre[0], centre[1], heading))[0]
    return bool(-behind <= local[0] <= ahead and abs(local[1]) <= 5.0)
