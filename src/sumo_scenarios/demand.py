"""Traffic demand from a seed, the cyclists and the people walking, and the parked or dwelling
vehicles a scenario places.

Trips are drawn between car-reachable edges; SUMO routes them at insertion. Densities are
vehicles per lane-kilometre present in steady state, so towns of any size feel alike.
Pedestrians walk between the sidewalks of a net that has them (SUMO routes each walk over
sidewalks, walking areas and crossings at insertion, and moves them with its striping model);
their densities are persons per kilometre of sidewalk present in steady state.
"""
from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from sumo_scenarios.netmap import NetMap

DENSITIES_VEH_PER_LANE_KM = {"empty": 0.0, "light": 1.0, "medium": 2.5, "dense": 5.0}
TRIP_DURATION_GUESS_S = 45.0
# persons per km of sidewalk at each traffic level: light, a few people per block; dense, a busy high street
PEDESTRIANS_PER_SIDEWALK_KM = {"empty": 0.0, "light": 4.0, "medium": 10.0, "dense": 20.0}
WALK_DURATION_GUESS_S = 150.0  # a walk of about 200 m at SUMO's default 1.39 m/s
# cyclists, where a town has them: this share of the vehicles present at each traffic level (one in
# eight; a city's streets at rush hour), riding SUMO's bicycle class at up to 5.5 m/s
CYCLIST_SHARE = 0.125
RIDE_DURATION_GUESS_S = 90.0  # a ride of about 450 m

VTYPES = {
    # id: (vClass, length_m, width_m, height_m, max_speed_mps, colour)
    "car": ("passenger", 4.5, 1.8, 1.5, 16.0, "0.7,0.1,0.1"),
    "van": ("delivery", 6.0, 2.1, 2.4, 14.0, "0.9,0.9,0.9"),
    "bus": ("bus", 12.0, 2.5, 3.2, 13.0, "0.1,0.3,0.8"),
    "bike": ("bicycle", 1.8, 0.65, 1.6, 5.5, "0.1,0.6,0.1"),
}
TRAFFIC_MIX = (("car", 0.86), ("van", 0.08), ("bus", 0.06))


class DemandError(ValueError):
    pass


@dataclass(frozen=True)
class ParkedVehicle:
    """A vehicle the scenario puts at a stop: in a parking area, or dwelling at a bus stop."""

    id: str
    vtype: str  # key of VTYPES
    lane: str
    pos_m: float
    parking_area: str = ""
    bus_stop: str = ""


def vtype_xml() -> str:
    rows = []
    for vid, (vclass, length, width, height, vmax, colour) in VTYPES.items():
        rows.append(f'    <vType id="{vid}" vClass="{vclass}" length="{length}" width="{width}" '
                    f'height="{height}" maxSpeed="{vmax}" color="{colour}" speedDev="0.1"/>')
    return "\n".join(rows)


def _edge_graph(nm: NetMap) -> dict[str, set[str]]:
    g: dict[str, set[str]] = {}
    for frm, links in nm.links.items():
        fe = nm.lanes[frm].edge_id
        for lk in links:
            if nm.lanes[lk.to_lane].allows_car:
                g.setdefault(fe, set()).add(nm.lanes[lk.to_lane].edge_id)
    return g


def _reachable(g: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = {start}, [start]
    while todo:
        for nxt in g.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    seen.discard(start)
    return seen


def _check_density(density: str, table: dict) -> None:
    if density not in table:
        raise DemandError(f"unknown traffic density {density!r}; use one of {', '.join(table)}")


def _car_lane_km(nm: NetMap, edges: list[str]) -> float:
    return sum(nm.lanes[l].length_m for e in edges for l in nm.car_lanes_of_edge(e)) / 1000.0


def _trip_ends(nm: NetMap, edges: list[str]) -> tuple[dict[str, list[str]], list[str]]:
    """For trips among `edges`: each edge's reachable destinations among them (sorted), and the
    edges that reach any (the sources)."""
    g = _edge_graph(nm)
    allowed = set(edges)
    reach = {e: sorted(_reachable(g, e) & allowed) for e in edges}
    return reach, [e for e in edges if reach[e]]


def traffic_trips(nm: NetMap, density: str, rng: np.random.Generator, horizon_s: float,
                  begin_s: float = 0.0) -> list[tuple[float, str, str, str]]:
    """(depart_s, vtype, from_edge, to_edge) for the traffic at `density`, sorted by time."""
    _check_density(density, DENSITIES_VEH_PER_LANE_KM)
    edges = sorted(e for e, ls in nm.edges_lanes.items()
                   if not e.startswith(":") and nm.car_lanes_of_edge(e))
    rate = DENSITIES_VEH_PER_LANE_KM[density] * _car_lane_km(nm, edges) / TRIP_DURATION_GUESS_S
    if rate <= 0 or not edges:
        return []
    reach, sources = _trip_ends(nm, edges)
    n = rng.poisson(rate * (horizon_s - begin_s))
    times = np.sort(rng.uniform(begin_s, horizon_s, n))
    kinds, probs = zip(*TRAFFIC_MIX)
    out = []
    for t in times:
        frm = sources[rng.integers(len(sources))]
        to = reach[frm][rng.integers(len(reach[frm]))]
        out.append((round(float(t), 1), kinds[rng.choice(len(kinds), p=probs)], frm, to))
    return out


def cyclist_trips(nm: NetMap, density: str, rng: np.random.Generator, horizon_s: float) -> list[tuple]:
    """(depart_s, "bike", from_edge, to_edge) for the cyclists riding at `density` (a traffic level),
    sorted by time: CYCLIST_SHARE of the vehicles `traffic_trips` keeps present, between edges a
    bicycle may use (SUMO keeps them to a net's bike lanes where it has them). The steady-state
    share is under way at once, spread over the first ride's length."""
    _check_density(density, DENSITIES_VEH_PER_LANE_KM)
    edges = sorted(e for e, ls in nm.edges_lanes.items()
                   if not e.startswith(":") and nm.car_lanes_of_edge(e)
                   and any(nm.lanes[l].allows_bicycle for l in ls))
    present = CYCLIST_SHARE * DENSITIES_VEH_PER_LANE_KM[density] * _car_lane_km(nm, edges)
    if present <= 0 or not edges:
        return []
    reach, sources = _trip_ends(nm, edges)
    if not sources:
        return []
    times = np.concatenate([rng.uniform(0.0, RIDE_DURATION_GUESS_S, rng.poisson(present)),
                            rng.uniform(0.0, horizon_s, rng.poisson(present / RIDE_DURATION_GUESS_S * horizon_s))])
    out = []
    for t in np.sort(times):
        frm = sources[rng.integers(len(sources))]
        out.append((round(float(t), 1), "bike", frm, reach[frm][rng.integers(len(reach[frm]))]))
    return out


def has_bike_lanes(nm: NetMap) -> bool:
    return any(ln.is_bike_lane for ln in nm.lanes.values())


def sidewalk_edges(nm: NetMap) -> list[str]:
    """The normal edges with a lane only people may use (a sidewalk), sorted."""
    return sorted({ln.edge_id for ln in nm.lanes.values() if ln.is_sidewalk})


def pedestrian_walks(nm: NetMap, density: str, rng: np.random.Generator,
                     horizon_s: float) -> list[tuple[float, str, str, str]]:
    """(depart_s, from_edge, to_edge, depart_pos) of the people walking at `density` (a traffic
    level), sorted by time; none on a net without sidewalks. The steady-state crowd sets off at
    once from random places along their first sidewalk (depart_pos "random"), so a town is as busy
    after a short warm-up as it will be; others set off from a sidewalk's start as people arrive."""
    _check_density(density, PEDESTRIANS_PER_SIDEWALK_KM)
    edges = sidewalk_edges(nm)
    km = sum(nm.lanes[l].length_m for e in edges for l in nm.edges_lanes[e] if nm.lanes[l].is_sidewalk) / 1000.0
    crowd = PEDESTRIANS_PER_SIDEWALK_KM[density] * km
    if crowd <= 0 or len(edges) < 2:
        return []
    n0 = rng.poisson(crowd)
    times = np.sort(rng.uniform(0.0, horizon_s, rng.poisson(crowd / WALK_DURATION_GUESS_S * horizon_s)))
    out = []
    for k, t in enumerate(np.concatenate([np.zeros(n0), times])):
        i, j = rng.choice(len(edges), 2, replace=False)
        out.append((round(float(t), 1), edges[i], edges[j], "random" if k < n0 else ""))
    return out


def routes_xml(nm: NetMap, trips, parked: list[ParkedVehicle], walks=()) -> str:
    """A SUMO route file with the vehicle types, the parked vehicles, the traffic trips and the
    pedestrians' walks (interleaved by departure: SUMO reads a route file in time order)."""
    rows = ['<?xml version="1.0" encoding="UTF-8"?>', "<routes>", vtype_xml()]
    for pv in parked:
        if pv.vtype not in VTYPES:
            raise DemandError(f"parked vehicle {pv.id}: unknown type {pv.vtype!r}")
        edge = nm.lanes[pv.lane].edge_id
        idx = nm.lanes[pv.lane].index
        where = (f'parkingArea={quoteattr(pv.parking_area)}' if pv.parking_area else
                 f'busStop={quoteattr(pv.bus_stop)}' if pv.bus_stop else
                 f'lane="{pv.lane}" endPos="{pv.pos_m:.2f}"')
        rows.append(f'    <vehicle id={quoteattr(pv.id)} type="{pv.vtype}" depart="0" departLane="{idx}" '
                    f'departPos="{max(pv.pos_m - 0.5, 0.0):.2f}" departSpeed="0">'
                    f'<route edges="{edge}"/><stop {where} duration="1000000" parking="true"/></vehicle>')
    timed = [(t, 0, i, f'    <trip id="t{i}" type="{vt}" depart="{t:.1f}" from="{frm}" to="{to}" '
                       'departLane="best" departSpeed="max"/>') for i, (t, vt, frm, to) in enumerate(trips)]
    timed += [(t, 1, i, f'    <person id="p{i}" depart="{t:.1f}"' + (f' departPos="{pos}"' if pos else "")
                       + f'><walk from="{frm}" to="{to}"/></person>') for i, (t, frm, to, pos) in enumerate(walks)]
    rows += [row for *_, row in sorted(timed)]
    rows.append("</routes>")
    return "\n".join(rows) + "\n"
