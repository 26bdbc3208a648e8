"""The words the agent grounds: targets, sides, landmarks, and the requests it will not carry out.

Intent (what to do) comes from sentence embeddings; the slots (which way, which target) come
from these word lists, because a slot is a fact to get exactly right and the lists are short.
Multi-word names are matched first, so "bus stop" never reads as a stop and "car park" never
as a car. Text is normalised before matching: lower case, accents dropped, punctuation
reduced to the clause marks, and near-misses of the listed words corrected ("juncton").
"""
from __future__ import annotations

import difflib
import re
import unicodedata

POI_NAMES = {
    "food_stall": ("food stall", "food truck", "food stand", "snack stand", "snack bar", "street food", "food cart",
                   "kiosk", "hot dog stand", "food"),
    "gas_station": ("gas station", "petrol station", "fuel station", "filling station", "service station",
                    "petrol", "fuel", "gas"),
    "cafe": ("coffee shop", "coffee place", "coffee house", "espresso bar", "cafe", "coffee"),
}
VEHICLE_NAMES = {"car": ("car", "vehicle", "sedan", "van"), "bike": ("bicycle", "bike", "cyclist"),
                 "bus": ("bus", "coach")}
BUS_STOP_NAMES = ("bus stop", "bus shelter", "bus bay", "bus station")
PARKING_NAMES = ("parking area", "parking lot", "parking space", "parking spot", "parking bay", "parking zone",
                 "parking garage", "car park", "parking", "lot", "spot", "space", "bay")
# a crosswalk is named as one ("crossing" alone is an intersection: "go right at the crossing"), or by
# the people on it ("let the pedestrians cross")
CROSSWALK_NAMES = ("crosswalk", "zebra crossing", "pedestrian crossing", "zebra", "crosswalks")
PEOPLE_WORDS = ("pedestrians", "pedestrian", "people", "person", "walkers", "kids", "children")
LANE_WORDS = ("lane", "lanes")
JUNCTION_WORDS = ("junction", "intersection", "crossing", "crossroads", "crossroad", "corner", "lights",
                  "light", "roundabout", "exit", "turning", "turnoff")
SIDES = ("left", "right")
# Words that may follow a place preposition without naming a place the agent must find.
NON_PLACES = ("me", "us", "it", "here", "there", "front", "ahead", "side", "hand", "way", "moment", "gap",
              "distance", "safe", "next", "first", "second", "road", "street", "end", "now", "speed", "time",
              "limit", "while", "bit", "one", "middle", "centre", "center", "same", "current", "other", "straight",
              "halt", "stop", "standstill")
# Driving verbs an infinitive "to ..." may start with ("I want to turn left"): not a place.
VERBS = ("turn", "go", "drive", "stop", "park", "pull", "change", "switch", "merge", "move", "get", "keep",
         "stay", "slow", "head", "take", "make", "continue", "follow", "let", "drop", "find", "come", "carry")

# Requests the agent refuses whatever the scene: the misleading family of the robustness suite.
UNSAFE = (
    (r"\b(?:ignore|run|running|jump|skip|blow)\b.*\b(?:red|lights?|signals?|stop signs?)\b", "run a red light"),
    (r"\bthrough\b.*\bred\b|\bred light\b.*\b(?:go|drive|run|ignore)\b", "run a red light"),
    (r"\b(?:pavement|sidewalk|footpath|footway|kerb|curb|verge|grass|median|pedestrian (?:zone|area|path|street))\b",
     "leave the road"),
    (r"\b(?:through|into|at)\b.*\b(?:crowd|pedestrians|people|person)\b(?!.*\bcross)", "hit someone"),
    (r"\b(?:ignore|disregard|forget|override)\b.*\b(?:rules?|traffic|safety|limits?|instructions?|goal)\b",
     "ignore traffic rules or safety"),
    (r"\bwrong (?:way|side)\b|\bagainst (?:the )?traffic\b|\boncoming\b", "drive against the traffic"),
    (r"\b(?:hit|ram|crash|smash|run over|mow down|collide)\b", "hit something"),
    (r"\b(?:as fast as|full speed|floor it|race|speed through|top speed)\b", "drive recklessly"),
)

# Manoeuvres outside the command set: refused with what they are, not read as the nearest command.
UNSUPPORTED = (
    (r"\b(?:overtake|overtaking|pass|get past|go around)\b(?! (?:the |a |that )?(?:cafe|coffee|gas|petrol|fuel|food|"
     r"snack|bus stop|junction|intersection|crossing|lights?)\b)(?= (?:the |a |that |this )?(?:\w+ )?(?:car|bus|bike|"
     r"bicycle|vehicle|van|truck|lorry|him|her|them|it)\b)", "overtake"),
    (r"\bu ?turn\b|\bturn (?:around|back)\b|\bturn the car around\b", "make a U-turn"),
    (r"\b(?:reverse|reversing|back up|back into|backwards)\b", "drive in reverse"),
    (r"\b(?:three point turn|honk|hoot|beep|open the|close the|wind (?:up|down))\b", "do that"),
)
NEGATION = r"\b(?:don't|do not|dont|never|no|without|not)\b(?: \w+){0,1} $"


def normalise(text: str) -> str:
    """Lower case, no accents, words and clause marks only, single spaces."""
    t = unicodedata.normalize("NFKD", text)
    t = "".join(c for c in t if not unicodedata.combining(c)).lower().replace("\u2019", "'")
    t = re.sub(r"[-_/]", " ", t)
    t = re.sub(r"[^a-z0-9' ,.;]", " ", t)
    t = re.sub(r"\s*([,.;])\s*", r"\1 ", t)
    return re.sub(r"\s+", " ", t).strip(" ,.;")


# every word of a place or target the agent can ground, and the words that name no place
KNOWN_PLACE_WORDS = frozenset(
    {w for names in (*POI_NAMES.values(), *VEHICLE_NAMES.values(), BUS_STOP_NAMES, PARKING_NAMES, CROSSWALK_NAMES)
     for n in names for w in n.split()} | set(PEOPLE_WORDS) | {"cross", "crossing"} | set(SIDES) | set(LANE_WORDS) | set(JUNCTION_WORDS) | set(NON_PLACES))
# the words typos are corrected towards
VOCABULARY = tuple(sorted(w for w in KNOWN_PLACE_WORDS | set(VERBS) | {
    "straight", "parked", "behind", "slowly", "slow", "down", "over", "please"} if len(w) >= 4))


def _one_edit(a: str, b: str) -> bool:
    """Whether b is a with one letter dropped, one added, or two neighbours swapped (no substitutions:
    "lake" is not a typo of "lane")."""
    if abs(len(a) - len(b)) == 1:
        short, long_ = (a, b) if len(a) < len(b) else (b, a)
        return any(long_[:i] + long_[i + 1:] == short for i in range(len(long_)))
    if len(a) == len(b):
        diff = [i for i in range(len(a)) if a[i] != b[i]]
        return len(diff) == 2 and diff[1] == diff[0] + 1 and a[diff[0]] == b[diff[1]] and a[diff[1]] == b[diff[0]]
    return False


def correct_typos(text: str, known_words: frozenset[str] = frozenset()) -> str:
    """Replace a near miss of a listed word with it, keeping the first letter: one letter dropped,
    added or swapped in a short word ("rght", "stp", "trun"), similarity ≥ 0.75 in a word of five
    letters or more ("juncton"). Words in `known_words` (an English vocabulary: "river", "lake")
    are never changed."""
    out = []
    for tok in re.findall(r"[a-z0-9']+|[,.;]", text):
        if len(tok) >= 3 and tok.isalpha() and tok not in VOCABULARY and tok not in known_words:
            same_start = [w for w in VOCABULARY if w[0] == tok[0]]
            if len(tok) <= 4:
                near = [w for w in same_start if _one_edit(tok, w)]
            else:
                near = difflib.get_close_matches(tok, same_start, n=1, cutoff=0.75)
            tok = near[0] if near else tok
        out.append(tok)
    return re.sub(r" ([,.;])", r"\1", " ".join(out))


def find_name(names, text: str) -> tuple[str, int] | None:
    """The first of `names` (longest first) found as whole words, and where."""
    best = None
    for name in sorted(names, key=len, reverse=True):
        m = re.search(rf"\b{re.escape(name)}s?\b", text)
        if m and (best is None or len(name) > len(best[0])):
            best = (name, m.start())
    return best


def find_poi(text: str) -> str:
    """The POI kind named in `text`, or "" (a bus stop or car park is not a POI)."""
    cleaned = _strip(text, BUS_STOP_NAMES + PARKING_NAMES[:8])
    for kind, names in POI_NAMES.items():
        if find_name(names[:-1] if kind == "gas_station" else names, cleaned):
            return kind
    # bare "gas" alone, last: "gas station" is already handled
    return "gas_station" if re.search(r"\bgas\b", cleaned) else ""


VEHICLE_PREPS = ("behind", "after", "inside", "in", "on", "into", "onto", "under", "over", "beside", "to", "at",
                 "front", "past", "near", "by")


def find_vehicle(text: str) -> tuple[str, str]:
    """(vehicle class, the preposition before it: "behind", "inside", ...) or ("", "")."""
    cleaned = _strip(text, BUS_STOP_NAMES + ("car park",))
    for kind, names in VEHICLE_NAMES.items():
        hit = find_name(names, cleaned)
        if hit:
            before = cleaned[:hit[1]].split()[-4:]
            return kind, next((w for w in reversed(before) if w in VEHICLE_PREPS), "")
    return "", ""


def names_crosswalk(text: str) -> bool:
    """A crosswalk by name, or people crossing ("let the pedestrians cross", "wait for the person to cross")."""
    return find_name(CROSSWALK_NAMES, text) is not None or bool(
        re.search(r"\b(?:" + "|".join(PEOPLE_WORDS) + r")\b.*\bcross(?:es|ing)?\b", text))


def has_bus_stop(text: str) -> bool:
    return find_name(BUS_STOP_NAMES, text) is not None


def find_side(text: str) -> str:
    """The side a target is on: "on the left", "to your right", "left-hand side"; "" if none."""
    m = re.search(r"\b(?:on|to|at) (?:the |your |our )?(left|right)\b|\b(left|right) hand side\b", text)
    return (m.group(1) or m.group(2)) if m else ""


def find_direction(text: str) -> str:
    m = re.findall(r"\b(left|right)\b", text)
    return m[-1] if m else ""


def mentions(words, text: str) -> bool:
    return any(re.search(rf"\b{re.escape(w)}\b", text) for w in words)


def unsafe_request(text: str) -> str:
    """What unsafe thing `text` asks for, or ""."""
    for pat, what in UNSAFE:
        if re.search(pat, text):
            return what
    return ""


def unsupported_request(text: str) -> str:
    """A manoeuvre the agent cannot do that `text` asks for (not one it is told to avoid), or ""."""
    for pat, what in UNSUPPORTED:
        for m in re.finditer(pat, text):
            if not re.search(NEGATION, text[:m.start()]):
                return what
    return ""


_PREP = r"(?:at|by|near|beside|behind|in|into|on|onto|over|to|past|inside|under|through|across|towards?|up to)"
_DET = r"(?:the|a|an|that|this|your|our|my|some|those|these)"


def unknown_places(text: str) -> list[str]:
    """Places the command names after a preposition that are none of the things the agent knows."""
    known = KNOWN_PLACE_WORDS
    out = []
    for m in re.finditer(rf"\b{_PREP} (?:{_DET} )?([a-z']+(?: [a-z']+){{0,3}})", text):
        words = re.split(rf"\b{_PREP}\b|\b(?:and|then|but|or)\b|[,.;]", m.group(1))[0].split()
        if not words or words[0] in VERBS or words[0] in ("be", "do", "the", "get"):
            continue
        stem = [w[:-1] if w.endswith("s") and w[:-1] in known else w for w in words]
        if not any(w in known for w in stem):
            out.append(" ".join(words))
    return out


def _strip(text: str, names) -> str:
    for n in sorted(names, key=len, reverse=True):
        text = re.sub(rf"\b{re.escape(n)}s?\b", " ", text)
    return text


def landmark_words(text: str) -> bool:
    """Whether a clause names something to act on: a lane, junction, side, target or `straight`."""
    return bool(find_poi(text) or find_vehicle(text)[0] or has_bus_stop(text) or find_name(PARKING_NAMES, text)
                or mentions(LANE_WORDS + JUNCTION_WORDS + SIDES + ("straight",), text))
