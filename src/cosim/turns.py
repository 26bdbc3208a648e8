"""The turn intention an agent on every track is told (`Snapshot.next_turn`), read from the route.

What each track gives is `lego_protocol.tracks`; this is the part that needs the net.
"""
from __future__ import annotations

from cosim.route import pieces_ahead
from sumo_scenarios.netmap import NetMap

TURN_OF_DIRECTION = {"l": "left", "L": "left", "r": "right", "R": "right", "s": "straight"}  # "t", a U-turn, is none


def next_turn(nm: NetMap, lane_id: str, pos_m: float, route: list[str], search_m: float = 150.0) -> str:
    """Which way `route` goes at the first junction ahead within `search_m` that offers a choice:
    "left", "right", "straight", or "" (none within reach, or the route ends)."""
    for p in pieces_ahead(nm, lane_id, pos_m, route, search_m):
        if p.lane_id.startswith(":") or p.link is None:
            continue
        options = {lk.direction for lk in nm.successors(p.lane_id)}
        if len(options) > 1:
            return TURN_OF_DIRECTION.get(p.link.direction, "")
    return ""
