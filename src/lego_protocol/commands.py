"""Atomic driving commands: the kinds the annotator can ground, and a parser for their phrasings.

Composite commands ("Switch to the left lane and stop at the cafe") are split into atomic
steps by `lego_drive.commands`; this module only knows single steps.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

KINDS = ("keep_lane", "lane_left", "lane_right", "turn_left", "turn_right", "straight",
         "stop_bus_stop", "park_area", "park_behind", "stop_at", "slow_at", "stop_crossing")
VEHICLE_TARGETS = ("car", "bike", "bus")
POI_TARGETS = ("food_stall", "gas_station", "cafe")
# The targets a kind may name (keep_lane with a vehicle: follow it); these three must name one.
TARGETS_OF_KIND = {"park_behind": VEHICLE_TARGETS, "stop_at": POI_TARGETS, "slow_at": POI_TARGETS,
                   "keep_lane": VEHICLE_TARGETS}
NEEDS_TARGET = ("park_behind", "stop_at", "slow_at")
# How success is judged: stop there, pass through it, or pass it below a speed.
MODE_OF_KIND = {"keep_lane": "pass", "lane_left": "pass", "lane_right": "pass", "turn_left": "pass",
                "turn_right": "pass", "straight": "pass", "stop_bus_stop": "stop", "park_area": "stop",
                "park_behind": "stop", "stop_at": "stop", "slow_at": "slow", "stop_crossing": "stop"}
# Command-type groups of the paper's tables: I object-centric, II lane manoeuvre, III composite.
PAPER_TYPE = {"keep_lane": "II", "lane_left": "II", "lane_right": "II", "turn_left": "II",
              "turn_right": "II", "straight": "II", "stop_bus_stop": "I", "park_area": "I",
              "park_behind": "I", "stop_at": "I", "slow_at": "I", "stop_crossing": "I"}

EXAMPLES = ("Keep the lane", "Switch to the left lane", "Turn right at the next intersection",
            "Go straight at the intersection", "Stop at the bus stop", "Park in the parking area",
            "Park behind the bike in front", "Stop at the cafe on the left",
            "Slow down at the food stall on the right", "Stop before the crosswalk")


class CommandError(ValueError):
    """A command that cannot be parsed, or cannot be grounded in the current scene."""


@dataclass(frozen=True)
class AtomicCommand:
    kind: str
    target: str = ""  # vehicle class or POI kind
    side: str = ""  # "left", "right" or "" (either)
    text: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise CommandError(f"unknown command kind {self.kind!r}; kinds: {', '.join(KINDS)}")

    @property
    def mode(self) -> str:
        return MODE_OF_KIND[self.kind]

    def describe(self) -> str:
        return self.text or " ".join(x for x in (self.kind, self.target, self.side) if x)


_POI = r"(?P<poi>food stall|food truck|gas station|petrol station|fuel station|cafe|café|coffee shop)"
_SIDE = r"(?:\s+(?:on|to)\s+(?:the|your)\s+(?P<side>left|right))?"
_PATTERNS: list[tuple[str, str]] = [
    ("keep_lane", r"(?:keep|maintain|stay in|follow|continue in|drive in)\s+(?:the\s+|your\s+)?(?:same\s+|current\s+|this\s+)?lane"),
    ("lane_change", r"(?:switch|change|move|merge|shift)\s+(?:over\s+)?(?:to|into|onto)\s+the\s+(?P<dir>left|right)(?:\s+hand)?\s+lane"),
    ("lane_change", r"change\s+lanes?\s+to\s+the\s+(?P<dir>left|right)"),
    ("turn", r"(?:turn|go|head|take\s+(?:a\s+)?)\s*(?P<dir>left|right)(?:\s+(?:at|from|on)\b.*)?"),
    ("turn", r"take\s+the\s+(?P<dir>left|right|straight)\s+(?:exit|turn|road)\b.*"),
    ("turn", r"(?:go|drive|continue|head)\s+(?P<dir>straight)(?:\s+(?:on|ahead|through|at)\b.*)?"),
    ("stop_bus_stop", r"(?:stop|pull\s+over|wait|halt)\s+(?:at|near|by|next\s+to)\s+the\s+bus\s+stop.*"),
    ("park_area", r"park\s+(?:in|at)\s+the\s+(?:parking\s+(?:area|lot|bay)|car\s+park)"),
    ("park_behind", r"park\s+(?:behind|after)\s+the\s+(?P<veh>bike|bicycle|car|bus)(?:\s+(?:in\s+front|ahead))?"),
    ("stop_at", r"(?:stop|pull\s+over|halt|park)\s+(?:at|near|by|next\s+to|beside)\s+the\s+" + _POI + _SIDE),
    ("slow_at", r"slow\s+down\s+(?:at|near|by|next\s+to|for|beside)\s+the\s+" + _POI + _SIDE),
    # "crossing" alone is an intersection here ("go right at the crossing"): a crosswalk is named as one
    ("stop_crossing", r"(?:stop|wait|halt|pull\s+up)\s+(?:before|at|in\s+front\s+of|short\s+of|by)\s+the\s+"
                      r"(?:next\s+)?(?:crosswalk|zebra(?:\s+crossing)?|pedestrian\s+crossing)"),
    ("stop_crossing", r"(?:let|wait\s+for)\s+the\s+(?:pedestrians?|people|person)\s+(?:to\s+)?cross"),
]
_POI_CANON = {"food stall": "food_stall", "food truck": "food_stall", "gas station": "gas_station",
              "petrol station": "gas_station", "fuel station": "gas_station", "cafe": "cafe",
              "café": "cafe", "coffee shop": "cafe"}
_VEH_CANON = {"bike": "bike", "bicycle": "bike", "car": "car", "bus": "bus"}


def parse_atomic(text: str) -> AtomicCommand:
    """Parse one atomic command; raise `CommandError` with examples if it is not one."""
    if not isinstance(text, str) or not text.strip():
        raise CommandError("empty command")
    norm = re.sub(r"\s+", " ", text.strip().lower()).rstrip(".!")
    norm = re.sub(r"^(?:please\s+|now\s+|then\s+)+", "", norm)
    for kind, pat in _PATTERNS:
        m = re.fullmatch(pat, norm)
        if not m:
            continue
        g = m.groupdict()
        if kind == "lane_change":
            return AtomicCommand(f"lane_{g['dir']}", text=text)
        if kind == "turn":
            return AtomicCommand("straight" if g["dir"] == "straight" else f"turn_{g['dir']}", text=text)
        if kind == "park_behind":
            return AtomicCommand(kind, target=_VEH_CANON[g["veh"]], text=text)
        if kind in ("stop_at", "slow_at"):
            return AtomicCommand(kind, target=_POI_CANON[g["poi"]], side=g.get("side") or "", text=text)
        return AtomicCommand(kind, text=text)
    raise CommandError(f"cannot understand command {text!r}; try e.g. " + "; ".join(f'"{e}"' for e in EXAMPLES))


# -- composite commands as the simulator reads them -------------------------------------------
# The learned agent understands free text with `lego_drive.language`; the simulator, which must
# not depend on it, reads either the steps it is given (`kind[:target[:side]]` specs, what a
# suite or the CLI passes) or a command whose steps are each one of the phrasings above.
_THEN = re.compile(r"\s*(?:[,;.]\s*|\s)(?:and\s+)?(?:then|after that|afterwards)\b,?\s*|\s*[;.]\s+", re.I)


def step_spec(cmd: AtomicCommand) -> str:
    """`kind[:target[:side]]`, the form steps take in configs and results."""
    return ":".join([cmd.kind, cmd.target, cmd.side]).rstrip(":")


def parse_step_spec(spec: str) -> AtomicCommand:
    parts = str(spec).strip().split(":")
    if not parts[0] or len(parts) > 3:
        raise CommandError(f"a step is kind[:target[:side]], not {spec!r}; kinds: {', '.join(KINDS)}")
    kind, target, side = (parts + ["", ""])[:3]
    if side not in ("", "left", "right"):
        raise CommandError(f"step {spec!r}: side must be left or right")
    if target and target not in TARGETS_OF_KIND.get(kind, ()):
        raise CommandError(f"step {spec!r}: {kind} takes no target {target!r}")
    if kind in NEEDS_TARGET and not target:
        raise CommandError(f"step {spec!r}: {kind} needs a target")
    return AtomicCommand(kind, target, side, text=spec)


def parse_steps(text: str) -> list[AtomicCommand]:
    """The steps of a command made of phrasings `parse_atomic` knows, joined by "then", "and then", ";"."""
    parts = [p for p in _THEN.split(text.strip()) if p and p.strip(" ,.;")]
    if not parts:
        raise CommandError("empty command")
    steps = []
    for p in parts:
        halves = re.split(r"\s*,?\s+and\s+", p, maxsplit=1, flags=re.I)
        if len(halves) == 2:  # "X and Y" is two steps where both are steps ("turn right at ..." takes any tail)
            try:
                steps += [parse_atomic(h) for h in halves]
                continue
            except CommandError:
                pass
        steps.append(parse_atomic(p))
    return steps
