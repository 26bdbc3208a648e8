"""Where an episode starts and what is parked: chosen from the seed so the command can be grounded.

For a command that names a landmark the ego is spawned 45-70 m before it (walking back
across junctions where the landmark's lane is short); parked cars fill parking areas and
buses dwell at bus stops; for "park behind the X" an X is parked with room behind it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.annotate import EgoOnMap, ego_at_goal, ground
from lego_protocol.commands import VEHICLE_TARGETS, AtomicCommand, CommandError
from cosim.route import straight_route
from cosim.scene import StaticScene
from lego_protocol import geometry as geo
from sumo_scenarios.demand import ParkedVehicle
from sumo_scenarios.netmap import NetMap

SPAWN_BACK_M = (45.0, 70.0)
TURN_DIRS = {"turn_left": ("l", "L"), "turn_right": ("r", "R"), "straight": ("s",)}


@dataclass
class ScenarioPlan:
    command: AtomicCommand
    spawn_lane: str
    spawn_pos_m: float
    spawn_speed_mps: float
    route: list[str]
    parked: list[ParkedVehicle] = field(default_factory=list)
    target_id: str = ""


MIN_TURN_RUN_UP_M = 25.0  # the shortest run-up to a turn's junction when an earlier one offers the same turn
# (or the turn lane opens beside the through lane)


def _offers_turn(nm: NetMap, lane: str, dirs: tuple[str, ...]) -> bool:
    """Whether a turn of `dirs` would be grounded at the end of `lane` (as `annotate` grounds it)."""
    links = nm.successors(lane)
    return any(lk.direction in dirs for lk in links) and len({lk.direction for lk in links}) > 1


def upstream(nm: NetMap, lane: str, pos: float, back_m: float,
             turn_dirs: tuple[str, ...] = ()) -> tuple[str, float, list[str]] | None:
    """The lane position `back_m` before (lane, pos) along straight predecessors, and the edges between.
    With `turn_dirs`, the walk does not cross a junction that offers that turn (the turn would be
    grounded there, not at `lane`'s end), nor a lane split (a turn pocket: the car could come out of
    it on the through lane): it starts at the beginning of the lane after it instead, if that leaves
    `MIN_TURN_RUN_UP_M`."""
    edges = [nm.lanes[lane].edge_id]
    for _ in range(20):
        if pos - back_m >= 5.0:
            return lane, pos - back_m, edges
        back_m -= pos
        # not back through a U-turn: a dead-end stub's turnaround is no way a car drives on (a real
        # net's dead ends have them; ours are built without)
        preds = [p for p in nm.predecessors(lane) if nm.lanes[p].function == "normal" and nm.lanes[p].allows_car
                 and any(lk.to_lane == lane and lk.direction != "t" for lk in nm.links[p])]
        if not preds:
            return None
        straight = [p for p in preds if any(lk.to_lane == lane and lk.direction == "s" for lk in nm.links[p])]
        prev = (straight or preds)[0]
        if turn_dirs and (_offers_turn(nm, prev, turn_dirs) or _splits(nm, prev, lane)):
            return (lane, 5.0, edges) if pos - 5.0 >= MIN_TURN_RUN_UP_M else None
        lane = prev
        pos = nm.lanes[lane].length_m
        edges.insert(0, nm.lanes[lane].edge_id)
    return None


def _splits(nm: NetMap, pred: str, lane: str) -> bool:
    """Whether `pred` runs straight on into more lanes of `lane`'s road than `lane` alone (a turn
    pocket opening beside the through lane): a car from `pred` need not be on `lane` after it."""
    edge = nm.lanes[lane].edge_id
    return sum(lk.direction == "s" and nm.lanes[lk.to_lane].edge_id == edge for lk in nm.links[pred]) > 1


def _normal_car_lanes(nm: NetMap) -> list[str]:
    return sorted(l for l, ln in nm.lanes.items() if ln.function == "normal" and ln.allows_car)


def start_lanes(nm: NetMap, kind: str, lanes: list[str] | None = None) -> list[str]:
    """The lanes `plan_scenario` starts a lane keep, lane change or turn from (in id order), among
    `lanes` (default: the net's normal car lanes)."""
    lanes = _normal_car_lanes(nm) if lanes is None else lanes
    if kind == "keep_lane":
        return [l for l in lanes if nm.lanes[l].length_m >= 90]
    if kind in ("lane_left", "lane_right"):
        step = nm.left_index_step * (1 if kind == "lane_left" else -1)
        return [l for l in lanes if nm.lanes[l].length_m >= 100 and any(
            nm.lanes[o].index == nm.lanes[l].index + step for o in nm.car_lanes_of_edge(nm.lanes[l].edge_id))]
    dirs = TURN_DIRS[kind]
    if kind == "straight":
        return [l for l in lanes if any(lk.direction in dirs for lk in nm.successors(l))]
    return [l for l in lanes if _offers_turn(nm, l, dirs)]


def offered(nm: NetMap) -> dict[str, int]:
    """How many places of a net each command kind can start from (0: the net cannot ground it),
    counted the way `plan_scenario` picks them: what `towns list --net` shows."""
    lanes = _normal_car_lanes(nm)
    out = {k: len(start_lanes(nm, k, lanes)) for k in ("keep_lane", "lane_left", "lane_right", *TURN_DIRS)}
    out["stop_bus_stop"] = len(nm.bus_stops)
    out["park_area"] = len(nm.parking_areas)
    out["park_behind"] = sum(pa.capacity >= 3 for pa in nm.parking_areas.values())
    out["stop_crossing"] = len(start_lanes(nm, "straight", lanes)) if nm.crossings() else 0
    for poi in nm.pois.values():
        for kind in ("stop_at", "slow_at"):
            key = f"{kind}:{poi.type}"
            out[key] = out.get(key, 0) + 1
    return out


def _spawn_before(nm, lane, pos, rng, kind) -> tuple[str, float, list[str]]:
    back = float(rng.uniform(*SPAWN_BACK_M))
    dirs = TURN_DIRS.get(kind, ()) if kind != "straight" else ()
    up = upstream(nm, lane, pos, back, dirs)
    if up is None:  # a dead end or the net's edge behind: the shortest run-up there is
        up = upstream(nm, lane, pos, SPAWN_BACK_M[0], dirs)
    if up is None:
        raise CommandError(f"no room to start {SPAWN_BACK_M[0]:.0f} m before the target of {kind}")
    return up


def _first_that_fits(items: list, rng, spawn):
    """(item, spawn(item)) for the item drawn from `rng`, or the next after it (in list order) that
    `spawn` does not refuse with a `CommandError`; the first refusal if all are refused."""
    first = int(rng.integers(len(items)))
    why = None
    for item in (items[(first + k) % len(items)] for k in range(len(items))):
        try:
            return item, spawn(item)
        except CommandError as e:
            why = why or e
    raise why


def _first_with_room(nm, table: dict, rng, kind):
    """One of `table`'s bus stops or parking areas, drawn from `rng`, or the next after it (in id
    order) with room to start before it; with the spawn `_spawn_before` gives."""
    return _first_that_fits([table[i] for i in sorted(table)], rng,
                            lambda st: _spawn_before(nm, st.lane, st.start_m, rng, kind))


def _side_ok(d: float, side: str) -> bool:
    return (side == "left" and d > 0) or (side == "right" and d < 0) or (side == "" and d != 0)


def _parking_plan(nm: NetMap, cmd: AtomicCommand, rng: np.random.Generator, parked: list[ParkedVehicle]):
    """(spawn lane, position, route, parking area, parked vehicles) for parking in an area, or
    behind a vehicle of `cmd.target` that the scenario parks there."""
    if not nm.parking_areas:
        raise CommandError("this net has no parking areas")
    pa, (lane, pos, edges) = _first_with_room(nm, nm.parking_areas, rng, cmd.kind)
    route = edges + straight_route(nm, pa.lane)[1:]
    parked = [p for p in parked if p.parking_area != pa.id]
    n_lots = pa.capacity
    if cmd.kind == "park_area":
        n = int(rng.integers(0, max(n_lots - 1, 1)))
        parked += [ParkedVehicle(f"parked_{pa.id}_{i}", "car", pa.lane, pa.end_m, parking_area=pa.id)
                   for i in range(n)]
        return lane, pos, route, pa.id, parked
    if n_lots < 3:
        raise CommandError(f"parking area {pa.id} is too small to park behind a vehicle")
    # two cars first so the target never takes the rearmost lot; the episode frees the lot behind it
    for i in range(2):
        parked.append(ParkedVehicle(f"parked_{pa.id}_{i}", "car", pa.lane, pa.end_m, parking_area=pa.id))
    parked.append(ParkedVehicle(f"target_{cmd.target}", cmd.target, pa.lane, pa.end_m, parking_area=pa.id))
    if n_lots > 4:
        parked.append(ParkedVehicle(f"parked_{pa.id}_3", "car", pa.lane, pa.end_m, parking_area=pa.id))
    return lane, pos, route, pa.id, parked


def plan_scenario(scene: StaticScene, cmd: AtomicCommand, rng: np.random.Generator,
                  fill_parking: bool = True) -> ScenarioPlan:
    """Pick a spawn (and parked vehicles) for `cmd` from `rng`; raise `CommandError` if the town can't."""
    nm = scene.netmap
    lanes = _normal_car_lanes(nm)
    parked = _background_parking(nm, rng) if fill_parking else []
    kind = cmd.kind
    target_id = ""
    if kind == "keep_lane":
        cands = start_lanes(nm, kind, lanes)
        if not cands:
            raise CommandError("no lane of 90 m or more to keep")
        lane = cands[rng.integers(len(cands))]
        pos = float(rng.uniform(5.0, nm.lanes[lane].length_m - 50.0))
        route = straight_route(nm, lane)
    elif kind in ("lane_left", "lane_right"):
        cands = start_lanes(nm, kind, lanes)
        if not cands:
            raise CommandError(f"this town has no road with a lane to the {kind.split('_')[1]}")
        lane = cands[rng.integers(len(cands))]
        pos = float(rng.uniform(5.0, nm.lanes[lane].length_m - 60.0))
        route = straight_route(nm, lane)
    elif kind in TURN_DIRS:
        cands = start_lanes(nm, kind, lanes)
        if not cands:
            raise CommandError(f"no junction in this town allows {kind.replace('_', ' ')}")
        # the drawn approach, or the next (in id order) with room for a run-up to its junction
        _, (lane, pos, edges) = _first_that_fits(
            cands, rng, lambda a: _spawn_before(nm, a, nm.lanes[a].length_m, rng, kind))
        route = edges
    elif kind == "stop_crossing":  # the crossings are at junctions: start before one, as for going straight
        if not nm.crossings():
            raise CommandError("this net has no pedestrian crossings")
        cands = start_lanes(nm, "straight", lanes)
        if not cands:
            raise CommandError("no junction in this net to stop before the crossing of")
        _, (lane, pos, edges) = _first_that_fits(
            cands, rng, lambda a: _spawn_before(nm, a, nm.lanes[a].length_m, rng, "straight"))
        route = edges
    elif kind == "stop_bus_stop":
        if not nm.bus_stops:
            raise CommandError("this net has no bus stops")
        bs, (lane, pos, edges) = _first_with_room(nm, nm.bus_stops, rng, kind)
        route, target_id = edges + straight_route(nm, bs.lane)[1:], bs.id
        parked = [p for p in parked if p.bus_stop != bs.id]  # the stop itself is free
    elif kind in ("park_area", "park_behind"):
        lane, pos, route, target_id, parked = _parking_plan(nm, cmd, rng, parked)
    elif kind in ("stop_at", "slow_at"):
        cands = []
        for poi in sorted(nm.pois.values(), key=lambda p: p.id):
            if poi.type != cmd.target:
                continue
            for l in lanes:
                ln = nm.lanes[l]
                s, d = geo.project(ln.shape, [(poi.x_m, poi.y_m)])
                if 0.0 <= s[0] <= ln.length_m and abs(d[0]) <= 25.0 and _side_ok(d[0], cmd.side):
                    sibs = [nm.lanes[o].index for o in nm.car_lanes_of_edge(ln.edge_id)]
                    # the lane nearest the POI's side of the road
                    if ln.index == (max(sibs) if (d[0] > 0) != nm.lefthand else min(sibs)):
                        cands.append((l, float(s[0]), poi.id))
        if not cands:
            where = f" on the {cmd.side}" if cmd.side else ""
            raise CommandError(f"this town has no {cmd.target.replace('_', ' ')}{where} beside a road")
        l, s, target_id = cands[rng.integers(len(cands))]
        lane, pos, edges = _spawn_before(nm, l, s, rng, kind)
        route = edges + straight_route(nm, l)[1:]
    else:
        raise CommandError(f"no scenario for command kind {kind!r}")
    speed = float(min(nm.lanes[lane].speed_mps, 12.0) * rng.uniform(0.5, 0.8))
    return ScenarioPlan(cmd, lane, float(pos), speed, route, parked, target_id)


def plan_steps(scene: StaticScene, steps: list[AtomicCommand], rng: np.random.Generator, tries: int = 24,
               fill_parking: bool = True) -> ScenarioPlan:
    """A scenario for the first step from which every step can be grounded in turn.

    Each candidate start (drawn by `plan_scenario` for step 1) is checked on the map alone:
    step 1 is grounded from the start, step k+1 from where step k's goal leaves the ego. Traffic is not known yet,
    so the episode grounds each later step again when it starts it.
    """
    nm = scene.netmap
    why = ""
    for _ in range(tries):
        # what the map cannot offer at all (no bus stops) ends here; a start the step cannot be
        # grounded from (a turn whose junction is not the next one) is drawn again
        plan = plan_scenario(scene, steps[0], rng, fill_parking)
        if len(steps) == 1 and (steps[0].kind == "park_behind" or steps[0].target in VEHICLE_TARGETS):
            return plan  # its target is a vehicle the episode places: nothing to check on the map
        ego = EgoOnMap(plan.spawn_lane, plan.spawn_pos_m, list(plan.route))
        try:
            goal = ground(steps[0], scene, ego, (), allow_blocked=True)
            for nxt in steps[1:]:
                goal = ground(nxt, scene, ego_at_goal(nm, goal), (), allow_blocked=True)
            return plan
        except CommandError as e:
            why = str(e)
    raise CommandError(f"no start in {tries} tries from which every step can be done in turn (last: {why})")


def _background_parking(nm: NetMap, rng: np.random.Generator) -> list[ParkedVehicle]:
    """Some parked cars in every parking area and dwelling buses at half the bus stops."""
    out = []
    for pa in sorted(nm.parking_areas.values(), key=lambda p: p.id):
        for i in range(int(rng.integers(0, max(pa.capacity // 2, 1) + 1))):
            out.append(ParkedVehicle(f"parked_{pa.id}_{i}", "car", pa.lane, pa.end_m, parking_area=pa.id))
    for bs in sorted(nm.bus_stops.values(), key=lambda b: b.id):
        if rng.random() < 0.5:
            out.append(ParkedVehicle(f"bus_{bs.id}", "bus", bs.lane, bs.end_m, bus_stop=bs.id))
    return out
