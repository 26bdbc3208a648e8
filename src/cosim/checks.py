"""What is checked after every simulation step: collisions, leaving the road, wrong-way driving, a
blocked ego, red lights run, crossings driven over while someone was on them.

Each check reads the world and returns a `CheckOutcome`: the events to publish, what to add
to the episode's `Infractions`, and a termination when it ends the episode. The closed loop and
the Gymnasium env run the same list (`default_checks`), so an infraction counts the same in both.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.infractions import BLOCKED_AFTER_S, BlockedClock
from cosim.world import STEP_S, World
from lego_protocol import geometry as geo


@dataclass
class CheckOutcome:
    events: list[tuple[str, str]] = field(default_factory=list)  # (event kind, detail)
    infractions: dict[str, float] = field(default_factory=dict)  # added to Infractions' fields of the same name
    termination: str = ""  # "" while the episode goes on


NOTHING = CheckOutcome()


class RedLightCheck:
    """A lane change across a stop line whose signal showed red."""

    def __init__(self, world: World):
        self.prev_lane = world.ego_lane

    def update(self, world: World, moved_m: float) -> CheckOutcome:
        lane = world.ego_lane
        if lane == self.prev_lane:
            return NOTHING
        ran = world.red_light_crossed(self.prev_lane, lane)
        self.prev_lane = lane
        return CheckOutcome([("red_light", ran)], {"red_light_runs": 1}) if ran else NOTHING


# below this the ego stands: a person who walks into it is not hit by it (SUMO's people do not see the
# ego's body, and downtown's parking bays reach over the sidewalk's edge)
STANDING_MPS = 0.1


class CollisionCheck:
    """Contact with a person (while the ego moves), a cyclist, a vehicle (moving or parked) or a
    static object; ends the episode."""

    def __init__(self, world: World):
        self.hits: list[str] = []  # what the ego touched, when it did

    def update(self, world: World, moved_m: float) -> CheckOutcome:
        people = world.ego_person_hits() if world.ego.speed_mps > STANDING_MPS else []
        hits, static_hits = world.ego_collisions(), world.ego_static_hits()
        if not (hits or static_hits or people):
            return NOTHING
        parked = {v.id for v in world.vehicles() if v.parked}
        riding = {v.id for v in world.vehicles() if v.cls == "bike" and not v.parked}
        self.hits = people + hits + static_hits
        return CheckOutcome([("collision", ",".join(self.hits))],
                            {"collisions_pedestrian": len(people),
                             "collisions_cyclist": sum(h in riding for h in hits),
                             "collisions_parked": sum(h in parked for h in hits),
                             "collisions_vehicle": sum(h not in parked and h not in riding for h in hits),
                             "collisions_static": len(static_hits)}, "collision")


class OffroadCheck:
    """Time and distance with the body off the drivable surface; an event the first time."""

    def __init__(self, world: World):
        self.ever = False

    def update(self, world: World, moved_m: float) -> CheckOutcome:
        if not world.ego_offroad():
            return NOTHING
        events = [] if self.ever else [("offroad", "")]
        self.ever = True
        return CheckOutcome(events, {"offroad_s": STEP_S, "offroad_m": moved_m})


class WrongWayCheck:
    """Time and distance against the lane's direction; an event the first time."""

    def __init__(self, world: World):
        self.seconds = 0.0

    def update(self, world: World, moved_m: float) -> CheckOutcome:
        if not world.ego_wrong_way():
            return NOTHING
        events = [("wrong_way", "")] if self.seconds == 0.0 else []
        self.seconds += STEP_S
        return CheckOutcome(events, {"wrong_way_s": STEP_S, "wrong_way_m": moved_m})


class BlockedCheck:
    """No progress for `BLOCKED_AFTER_S` (waiting at a red light does not count); ends the episode."""

    def __init__(self, world: World):
        self.clock = BlockedClock()

    def update(self, world: World, moved_m: float) -> CheckOutcome:
        if self.clock.update(world.ego_centre(), STEP_S, world.ego_facing_red()) < BLOCKED_AFTER_S:
            return NOTHING
        return CheckOutcome([("blocked", "")], {"blocked": 1}, "blocked")


class CrossingCheck:
    """The ego's body on a pedestrian crossing while a person is on it: one infraction per crossing
    driven over (people walking on it when the car entered, or stepping on while it is there)."""

    def __init__(self, world: World):
        boxes = world.crossing_boxes()
        self.crossings = [(b.edge_id, b.corners) for b in boxes]
        self.centres = np.array([b.centre for b in boxes]) if boxes else np.zeros((0, 2))
        self.on: set[str] = set()  # the crossings the ego is on now
        self.counted: set[str] = set()  # ... and of those, the ones already counted this time over

    def update(self, world: World, moved_m: float) -> CheckOutcome:
        if not self.crossings:
            return NOTHING
        c = world.ego_centre()
        near = np.flatnonzero(np.hypot(*(self.centres - c).T) < 15.0)
        mine = world.ego_corners()
        on = {self.crossings[i][0] for i in near if geo.boxes_overlap(mine, self.crossings[i][1])}
        self.counted &= on
        self.on = on
        if not on - self.counted:
            return NOTHING
        walking = {p.road_id for p in world.persons()}
        ran = sorted((on - self.counted) & walking)
        if not ran:
            return NOTHING
        self.counted |= set(ran)
        return CheckOutcome([("crossing_not_yielded", ",".join(ran))], {"crossing_not_yielded": len(ran)})


# in the order they run: a check that ends the episode stops the ones after it
CHECKS = (RedLightCheck, CollisionCheck, OffroadCheck, WrongWayCheck, BlockedCheck, CrossingCheck)


def default_checks(world: World) -> list:
    """Fresh checks for an episode that starts now (each keeps its own state)."""
    return [c(world) for c in CHECKS]
