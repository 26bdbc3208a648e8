"""Commands whose place is not in the frame: what the goal network should say is not in view.

Every stored command has its goal in view (within the dataset's 60 m), so a network trained on
them alone always finds a goal: asked for the food stall with the stall 62 m on, the shipped
checkpoint put a confident mask 15-20 m ahead on an empty road, three frames agreed, and the
learned agent stopped there (docs/agent.md). An absent command is a place step (a stop or
slow-down at a point of interest, a bus stop, a parking area) drawn for a frame that shows no
place of its kind, or shows one only beyond `beyond_m`; the goal network's presence head is
taught 0 for it (lego_drive.train).

No libsumo: training and evaluation draw them from the stored frame records.
"""
from __future__ import annotations

import math

import numpy as np

from lego_drive.data.grammar import Step, phrase

# a landmark kind in a frame record, and the steps whose goal it grounds
PLACE_STEPS: dict[str, tuple[Step, ...]] = {
    "cafe": (("stop_at", "cafe", ""), ("slow_at", "cafe", "")),
    "gas_station": (("stop_at", "gas_station", ""), ("slow_at", "gas_station", "")),
    "food_stall": (("stop_at", "food_stall", ""), ("slow_at", "food_stall", "")),
    "bus_stop": (("stop_bus_stop", "", ""),),
    "parking_area": (("park_area", "", ""),),
}
# beyond this a place in view is too far to ground: the dataset grounds goals to 60 m, and
# between the two a frame is left out either way
ABSENT_BEYOND_M = 75.0


def landmark_range_m(landmark: dict) -> float:
    """The nearest corner of a record's landmark footprint (ego frame, m)."""
    pts = landmark.get("footprint") or [[landmark["x_m"], landmark["y_m"]]]
    return float(min(math.hypot(x, y) for x, y in pts))


def absent_steps(record: dict, beyond_m: float = ABSENT_BEYOND_M) -> list[Step]:
    """The place steps a frame record cannot ground: no landmark of their kind in view nearer than
    `beyond_m` (a landmark hidden behind a building still counts as in view: none is guessed)."""
    near = {lm["kind"] for lm in record["landmarks"] if landmark_range_m(lm) < beyond_m}
    return [s for kind, steps in PLACE_STEPS.items() if kind not in near for s in steps]


def draw_absent(records: list[dict], seed: int, split: str = "train",
                beyond_m: float = ABSENT_BEYOND_M) -> list[tuple[int, Step, str]]:
    """One absent command per record that has one: (record index, step, its wording), seeded.
    The wording is the grammar's, from the forms `split` may use."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 401]))
    out = []
    for i, rec in enumerate(records):
        steps = absent_steps(rec, beyond_m)
        if not steps:
            continue
        step = steps[int(rng.integers(len(steps)))]
        out.append((i, step, phrase([step], rng, split).text))
    return out
