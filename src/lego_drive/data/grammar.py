"""The command grammar: how people phrase each intent, seeded, with wordings held out for val.

An intent is a tuple of atomic steps, each `(kind, target, side)` as in
`lego_protocol.commands.AtomicCommand`. Every atomic intent has at least ten templates ("forms");
about a fifth of them (`VAL_ONLY_FORMS` per intent) are used only in the val split, so a
model's loss on unseen wording can be measured. Composite commands join the steps' own
forms with a connector. No libsumo here: training and the closed-loop agent import this.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Step = tuple[str, str, str]  # kind, target, side

# Surface words for targets; the first is the canonical one.
POI_WORDS = {"food_stall": ("food stall", "food truck", "snack stand", "street food stand"),
             "gas_station": ("gas station", "petrol station", "fuel station", "filling station"),
             "cafe": ("cafe", "coffee shop", "café", "coffee place")}
VEHICLE_WORDS = {"car": ("car", "parked car", "vehicle"), "bike": ("bike", "bicycle", "parked bike"),
                 "bus": ("bus", "parked bus", "coach")}
SIDE_WORDS = {"left": (" on the left", " on your left", " to the left", " on the left-hand side"),
              "right": (" on the right", " on your right", " to the right", " on the right-hand side")}

# Templates per intent key. Slots: {dir} left/right, {poi}, {veh}, {side} (may be empty).
TEMPLATES: dict[str, tuple[str, ...]] = {
    "keep_lane": ("Keep the lane", "Stay in your lane", "Keep going in this lane", "Continue in the current lane",
                  "Just follow the road", "Don't change lanes", "Stay in lane and keep driving",
                  "Carry on straight in this lane", "Hold your lane", "Keep driving in the same lane",
                  "Stick to this lane", "Remain in the lane you're in"),
    "lane_change": ("Switch to the {dir} lane", "Change to the {dir} lane", "Move into the {dir} lane",
                    "Change lanes to the {dir}", "Merge {dir}", "Get into the {dir} lane",
                    "Shift over to the {dir} lane", "Take the {dir} lane", "Move over one lane to the {dir}",
                    "Pull into the {dir} lane", "Go over to the lane on the {dir}", "Slide into the {dir}-hand lane"),
    "turn": ("Turn {dir} at the next intersection", "Take the next {dir}", "Turn {dir} at the junction",
             "Make a {dir} turn", "Hang a {dir} at the junction", "Go {dir} at the crossing",
             "At the intersection, turn {dir}", "Take a {dir} up ahead", "Turn {dir} when you can",
             "Head {dir} at the next junction", "Swing {dir} at the intersection", "{Dir} at the next corner"),
    "straight": ("Go straight at the intersection", "Drive straight through the junction",
                 "Continue straight ahead", "Go straight on at the crossing", "Keep straight at the next junction",
                 "Straight on at the intersection", "Don't turn, go straight", "Head straight across",
                 "Carry straight on through the intersection", "Go across the junction",
                 "Drive on straight at the crossing", "Keep going straight past the junction"),
    "stop_bus_stop": ("Stop at the bus stop", "Pull over at the bus stop", "Drop me off by the bus stop",
                      "Halt at the bus stop", "Let me out at the bus stop", "Wait at the bus stop",
                      "Stop by the bus stop ahead", "Pull in at the bus stop", "Come to a stop at the bus stop",
                      "Bring us to the bus stop and stop", "Park at the bus stop for a moment",
                      "Stop next to the bus shelter"),
    "park_area": ("Park in the parking area", "Find a spot in the parking area", "Park in the car park",
                  "Pull into the parking lot", "Park in a free bay", "Find a parking space",
                  "Take a free parking spot", "Park over there in the parking area", "Leave the car in the lot",
                  "Pull into a parking bay", "Get us a parking spot ahead", "Park the car in the parking zone"),
    "park_behind": ("Park behind the {veh} in front", "Park behind the {veh}", "Pull in behind the {veh}",
                    "Stop behind the parked {veh}", "Park just behind that {veh}", "Get behind the {veh} and park",
                    "Find a spot behind the {veh}", "Park right after the {veh}", "Tuck in behind the {veh}",
                    "Stop and park behind the {veh} ahead", "Pull up behind the {veh} and park",
                    "Park up behind the {veh} over there"),
    "stop_at": ("Stop at the {poi}{side}", "Pull over at the {poi}{side}", "Stop by the {poi}{side}",
                "Halt next to the {poi}{side}", "Let me out at the {poi}{side}", "Drop me at the {poi}{side}",
                "We need to stop at the {poi}{side}", "Pull in at the {poi}{side}",
                "Take me to the {poi}{side} and stop", "Stop near the {poi}{side}",
                "Could we stop at the {poi}{side}", "Bring us to a halt at the {poi}{side}"),
    "slow_at": ("Slow down at the {poi}{side}", "Slow down near the {poi}{side}", "Ease off by the {poi}{side}",
                "Go slowly past the {poi}{side}", "Reduce speed at the {poi}{side}", "Drive slowly by the {poi}{side}",
                "Take it slow at the {poi}{side}", "Slow down when we pass the {poi}{side}",
                "Crawl past the {poi}{side}", "Brake a little at the {poi}{side}",
                "Slow down for the {poi}{side}", "Pass the {poi}{side} slowly"),
    "stop_crossing": ("Stop before the crosswalk", "Let the pedestrians cross", "Stop at the zebra crossing",
                      "Wait for the people to cross", "Halt before the pedestrian crossing",
                      "Stop short of the crosswalk", "Give way to the people on the crosswalk",
                      "Pull up at the zebra", "Stop and let the pedestrians cross",
                      "Wait at the crosswalk ahead", "Let the person cross the road", "Stop for the crosswalk"),
    "follow": ("Keep a safe distance to the car in front", "Follow the car ahead", "Stay behind the car in front",
               "Follow the vehicle in front at a safe distance", "Keep your distance from the car ahead",
               "Don't tailgate the car in front", "Trail the car ahead of us", "Stay a safe gap behind that car",
               "Follow that car", "Hang back behind the car in front", "Keep well behind the leading car",
               "Tag along behind the car ahead"),
}
VAL_ONLY_FORMS = 2  # per intent key: the last two templates of each list are never seen in training
CONNECTORS = (" and ", " and then ", ", then ", ", and after that ", " then ", ". After that, ")
PREFIXES = ("", "", "", "Please ", "Now ", "Okay, ", "Hey, ", "Alright, ")
SUFFIXES = ("", "", "", " please", " now", ", thanks")


def intent_key(kind: str, target: str = "") -> str:
    if kind == "keep_lane" and target:
        return "follow"
    if kind in ("lane_left", "lane_right"):
        return "lane_change"
    if kind in ("turn_left", "turn_right"):
        return "turn"
    return kind


def forms_of(key: str, split: str) -> list[int]:
    """Indices of the templates of `key` that `split` may use."""
    n = len(TEMPLATES[key])
    train = list(range(n - VAL_ONLY_FORMS))
    if split == "train":
        return train
    if split == "val":
        return list(range(n))
    raise ValueError(f"unknown split {split!r}; use train or val")


def is_val_only(key: str, form: int) -> bool:
    return form >= len(TEMPLATES[key]) - VAL_ONLY_FORMS


@dataclass(frozen=True)
class Phrase:
    text: str
    forms: tuple[str, ...]  # "key/index" of every step's template
    val_only: bool  # some step uses a wording that training never sees


def _fill(template: str, step: Step, rng: np.random.Generator) -> str:
    kind, target, side = step
    d = "left" if kind.endswith("left") else "right"
    out = template.replace("{dir}", d).replace("{Dir}", d.capitalize())
    if "{poi}" in out:
        words = POI_WORDS[target]
        out = out.replace("{poi}", words[int(rng.integers(len(words)))])
    if "{veh}" in out:
        words = VEHICLE_WORDS[target]
        out = out.replace("{veh}", words[int(rng.integers(len(words)))])
    if "{side}" in out:
        words = SIDE_WORDS.get(side, ("",))
        out = out.replace("{side}", words[int(rng.integers(len(words)))] if side else "")
    return out


def phrase(steps: tuple[Step, ...] | list[Step], rng: np.random.Generator, split: str = "train",
           val_only: bool | None = None) -> Phrase:
    """A seeded wording of `steps`. In val, `val_only=True` forces held-out forms, False forbids them."""
    if not steps:
        raise ValueError("an intent needs at least one step")
    parts, forms = [], []
    for i, step in enumerate(steps):
        key = intent_key(step[0], step[1])
        allowed = forms_of(key, split)
        if split == "val" and val_only is not None:
            held = [f for f in allowed if is_val_only(key, f)]
            seen = [f for f in allowed if not is_val_only(key, f)]
            allowed = held if val_only else seen
        f = allowed[int(rng.integers(len(allowed)))]
        text = _fill(TEMPLATES[key][f], step, rng)
        if i > 0:
            text = text[0].lower() + text[1:]
        parts.append(text)
        forms.append(f"{key}/{f}")
    text = parts[0]
    for p in parts[1:]:
        text += CONNECTORS[int(rng.integers(len(CONNECTORS)))] + p
    pre = PREFIXES[int(rng.integers(len(PREFIXES)))]
    if pre and not text.startswith("Could"):
        text = pre + text[0].lower() + text[1:]
    suf = SUFFIXES[int(rng.integers(len(SUFFIXES)))]
    if suf.strip(" ,").lower() not in text.lower():  # no "Now ... now", "Please ... please"
        text += suf
    held = any(is_val_only(key, int(f)) for key, f in (x.split("/") for x in forms))
    return Phrase(text, tuple(forms), held)
