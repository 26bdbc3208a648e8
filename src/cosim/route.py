"""Following lanes through junctions: the path ahead of (and behind) a lane position.

A route is a list of edge ids; where it is silent the path goes straight on (SUMO link
direction "s"), else takes the first link.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lego_protocol import geometry as geo
from sumo_scenarios.netmap import Link, NetMap


@dataclass
class Piece:
    lane_id: str
    from_m: float  # lane positions covered by this piece
    to_m: float
    start_s_m: float  # arc length along the path where the piece starts
    link: Link | None = None  # the link leaving the lane at its end, if the path continues


def _choose_link(nm: NetMap, lane_id: str, next_edge: str | None) -> Link | None:
    links = nm.successors(lane_id)
    if not links:
        return None
    if next_edge is not None:
        cand = [lk for lk in links if nm.lanes[lk.to_lane].edge_id == next_edge]
        if cand:
            idx = nm.lanes[lane_id].index
            return min(cand, key=lambda lk: abs(nm.lanes[lk.to_lane].index - idx))
    straight = [lk for lk in links if lk.direction == "s"]
    return (straight or links)[0]


def _internal_chain(nm: NetMap, link: Link) -> list[str]:
    chain, lane = [], link.via_lane
    while lane and lane in nm.lanes and lane.startswith(":"):
        chain.append(lane)
        nxt = nm.internal_next.get(lane)
        if nxt is None or not nxt.startswith(":"):
            break
        lane = nxt
    return chain


def pieces_ahead(nm: NetMap, lane_id: str, pos_m: float, route: list[str], horizon_m: float) -> list[Piece]:
    """Lane pieces from `pos_m` on `lane_id` forward for `horizon_m` metres."""
    out: list[Piece] = []
    s, lane, pos = 0.0, lane_id, pos_m
    for _ in range(64):
        ln = nm.lanes[lane]
        length = ln.length_m
        take = min(length - pos, horizon_m - s)
        piece = Piece(lane, pos, pos + max(take, 0.0), s)
        out.append(piece)
        s += max(take, 0.0)
        if s >= horizon_m - 1e-9:
            break
        if lane.startswith(":"):
            nxt = nm.internal_next.get(lane)
            if nxt is None:
                break
            lane, pos = nxt, 0.0
            continue
        edge = ln.edge_id
        nxt_edge = None
        if edge in route:
            i = route.index(edge)
            nxt_edge = route[i + 1] if i + 1 < len(route) else None
        link = _choose_link(nm, lane, nxt_edge)
        if link is None:
            break
        piece.link = link
        chain = _internal_chain(nm, link)
        lane, pos = (chain[0] if chain else link.to_lane), 0.0
    return out


def pieces_behind(nm: NetMap, lane_id: str, pos_m: float, horizon_m: float) -> list[Piece]:
    """Lane pieces behind `pos_m`, nearest first, following straight predecessors."""
    out: list[Piece] = []
    s, lane, pos = 0.0, lane_id, pos_m
    for _ in range(64):
        take = min(pos, horizon_m - s)
        out.append(Piece(lane, pos - max(take, 0.0), pos, -(s + max(take, 0.0))))
        s += max(take, 0.0)
        if s >= horizon_m - 1e-9:
            break
        preds = nm.internal_prev.get(lane) if lane.startswith(":") else None
        if preds is None:
            cands = nm.predecessors(lane)
            if not cands:
                break
            straight = [c for c in cands for lk in nm.links.get(c, [])
                        if lk.to_lane == lane and lk.direction == "s"]
            frm = (straight or cands)[0]
            link = next(lk for lk in nm.links[frm] if lk.to_lane == lane)
            chain = _internal_chain(nm, link)
            if chain:
                lane = chain[-1]
            else:
                lane = frm
        else:
            lane = preds
        pos = nm.lanes[lane].length_m
    return out


def _lane_slice(nm: NetMap, lane_id: str, from_m: float, to_m: float) -> np.ndarray:
    """Vertices of a lane's centre line between two lane positions (SUMO lengths, not shape lengths)."""
    ln = nm.lanes[lane_id]
    cum = nm.lane_arc(lane_id)
    scale = nm.length_per_drawn(lane_id)
    a, b = max(from_m / scale, 0.0), min(to_m / scale, cum[-1])
    if b <= a:
        b = a
    i, j = np.searchsorted(cum, [a, b], side="right") - 1
    i, j = min(max(i, 0), len(cum) - 2), min(max(j, 0), len(cum) - 2)
    sh = ln.shape

    def at(k, s):
        u = (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-12)
        return sh[k] + u * (sh[k + 1] - sh[k])

    return np.vstack([at(i, a)[None], sh[i + 1:j + 1], at(j, b)[None]])


def path_polyline(nm: NetMap, pieces: list[Piece]) -> np.ndarray:
    pts = [_lane_slice(nm, p.lane_id, p.from_m, p.to_m) for p in pieces]
    return geo.dedupe(np.vstack(pts)) if pts else np.zeros((0, 2))


def centre_line(nm: NetMap, lane_id: str, pos_m: float, route: list[str], behind_m: float = 50.0,
                ahead_m: float = 50.0) -> tuple[np.ndarray, float, list[Piece]]:
    """World polyline from `behind_m` back to `ahead_m` ahead; also the arc length of `pos_m` on it."""
    back = pieces_behind(nm, lane_id, pos_m, behind_m)
    fwd = pieces_ahead(nm, lane_id, pos_m, route, ahead_m)
    poly = path_polyline(nm, list(reversed(back)) + fwd)
    s_ego = -min(p.start_s_m for p in back) if back else 0.0
    return poly, s_ego, fwd


def straight_route(nm: NetMap, lane_id: str, length_m: float = 600.0, first: list[str] | None = None) -> list[str]:
    """Edges from the lane's edge onward, going straight where possible (or along `first`)."""
    pieces = pieces_ahead(nm, lane_id, 0.0, first or [], length_m)
    route = []
    for p in pieces:
        e = nm.lanes[p.lane_id].edge_id
        if not p.lane_id.startswith(":") and (not route or route[-1] != e):
            route.append(e)
    return route


LINK_DIRS = {"left": ("l", "L"), "right": ("r", "R"), "straight": ("s",)}


def lanes_ahead(nm: NetMap, lane_id: str, pos_m: float, route: list[str], search_m: float = 150.0):
    """(edges so far, lane id, links leaving it) for each lane ahead along the route, junctions skipped."""
    prefix: list[str] = []
    for p in pieces_ahead(nm, lane_id, pos_m, route, search_m):
        if p.lane_id.startswith(":"):
            continue
        edge = nm.lanes[p.lane_id].edge_id
        if not prefix or prefix[-1] != edge:
            prefix.append(edge)
        yield list(prefix), p.lane_id, nm.successors(p.lane_id)


def route_with_turn(nm: NetMap, lane_id: str, pos_m: float, route: list[str], turn: str,
                    search_m: float = 150.0) -> list[str] | None:
    """The route that takes `turn` ("left", "right", "straight") at the first junction ahead that
    offers a choice, or None if no junction within `search_m` lets this lane go that way."""
    dirs = LINK_DIRS[turn]
    for prefix, _, options in lanes_ahead(nm, lane_id, pos_m, route, search_m):
        match = [lk for lk in options if lk.direction in dirs]
        if match and (len({lk.direction for lk in options}) > 1 or turn == "straight"):
            return prefix + straight_route(nm, match[0].to_lane)
    return None
