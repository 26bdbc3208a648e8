"""Observation tracks: what an agent may read, enforced by the simulator before a message leaves it.

Modelled on the CARLA leaderboard's SENSORS and MAP tracks. Each track gives everything the
one before gives, and more:

| track | the agent reads |
| --- | --- |
| `sensors` | the camera frame and its model, the ego state (pose as an ideal odometry, speed, acceleration, steering, its own size) and the turn intention at the next junction (`Snapshot.next_turn`) |
| `map` | + the lane geometry around the ego (its lane and the neighbours, the road's bounds, lane ids) and the state of the lights ahead |
| `privileged` | + the ground-truth obstacle list (classes, boxes, velocities, `parked`), the landmarks (bus stops, parking areas, POIs with their footprints) and the crossings ahead with the people on them |

Landmarks are privileged, not map: they are the targets the commands name, so an agent that
read them would find "the bus stop" without looking. The goal hint is separate from the
track: the oracle and planner agents read it and are marked so in every result.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from lego_protocol.snapshot import LaneLine, Snapshot

TRACKS = ("sensors", "map", "privileged")


class TrackError(ValueError):
    """An agent that needs more than the run's track gives (refused before anything starts)."""


def rank(track: str) -> int:
    if track not in TRACKS:
        raise TrackError(f"unknown track {track!r}; tracks: {', '.join(TRACKS)}")
    return TRACKS.index(track)


def resolve_track(run_track: str, agent_track: str, agent: str = "the agent") -> str:
    """The track a run gives: its own (`run_track`), or the agent's where it names none. Raises
    `TrackError` when the agent needs a richer track than the run gives."""
    rank(agent_track)
    track = run_track or agent_track
    if rank(track) < rank(agent_track):
        raise TrackError(f"{agent} reads the {agent_track} track, and this run gives only {track} "
                         f"({describe(track)}); run it on --track {agent_track}")
    return track


def describe(track: str) -> str:
    return {"sensors": "camera, ego state, turn intention",
            "map": "camera, ego state, turn intention, lanes, lights",
            "privileged": "everything: + obstacles, landmarks, crossings with their people"}[track]


_NO_LINE = LaneLine("", np.zeros((0, 2)), np.zeros(0), 0.0)


def observe(snap: Snapshot, track: str) -> Snapshot:
    """`snap` as an agent on `track` sees it: what the track does not give is empty (lists, the
    lane line's points) or zero (the road's bounds), never a made-up value."""
    rank(track)
    if track == "privileged":
        return snap
    out = replace(snap, obstacles=[], landmarks=[], crossings=[])
    if track == "map":
        return out
    return replace(out, ego=replace(snap.ego, lane_id=""), ego_lane=_NO_LINE, left_lanes=[], right_lanes=[],
                   road_left_m=0.0, road_right_m=0.0, traffic_lights=[])
