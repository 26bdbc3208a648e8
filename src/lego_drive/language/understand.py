"""Free text -> a sequence of atomic steps, or a refusal with its reason.

1. Refuse unsafe requests outright (`lexicon.UNSAFE`) and empty text.
2. Split into clauses: "then", "after that", ";" and "." always separate steps; "and" and
   commas separate them only where each side is a command of its own (`Stop behind the bus
   and park` is one step, `Turn left and stop at the cafe` two). Every way of cutting the
   soft pieces is scored, and clauses that are no command at all ("I'm hungry, ...") may
   drop out.
3. Each clause's intent is the vote of its nearest neighbours, by MiniLM sentence embedding,
   among the wordings of the command grammar (`lego_drive.data.grammar`); a clause whose
   best neighbour is less similar than `min_similarity` is not a driving command.
4. The slots — which side, which target — come from the lexicon, and a clause that names a
   place the agent does not know ("on the roof of the building") is refused.

No network beyond MiniLM, deterministic, about 10 ms a command once the grammar is embedded.
"""
from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field

import torch

from lego_protocol.commands import AtomicCommand
from lego_drive.data.grammar import POI_WORDS, TEMPLATES, VEHICLE_WORDS
from lego_drive.language import lexicon as lx

STOPPING = ("stop_bus_stop", "park_area", "park_behind", "stop_at", "stop_crossing")
HARD_SPLIT = re.compile(r"(?:[,;.] |\s)(?:and )?(?:then|after that|afterwards|after this|once done)\b,? ?|[.;] ")
SOFT_SPLIT = re.compile(r", (?:and )?(?:also )?| and (?:also )?")
FILLERS = re.compile(r"\b(?:please|thanks|thank you|kindly|okay|ok|hey|alright|um+|uh+|er+|erm|hm+|so|well|"
                     r"like|you know|i mean|first|firstly|now|next up)\b")
MAX_SOFT_PIECES = 6
VOTE_TEMPERATURE = 0.03  # cosine units: a neighbour 0.03 less similar than the best counts e^-1 as much
WHAT_I_CAN_DO = ("keep or change lanes, turn left or right, go straight, follow the vehicle ahead, stop at a bus "
                 "stop, park in a parking area or behind a car, bike or bus, stop or slow down at a food stall, "
                 "gas station or cafe, stop before a crosswalk")


class UnderstandingError(ValueError):
    pass


@dataclass(frozen=True)
class Understanding:
    """What the agent made of a command: its steps in order, or a refusal and why."""

    text: str
    steps: tuple[AtomicCommand, ...] = ()
    refused: bool = False
    reason: str = ""
    similarity: tuple[float, ...] = field(default=(), compare=False)  # per step: the best neighbour's cosine

    def step_tuples(self) -> list[tuple[str, str, str]]:
        return [(s.kind, s.target, s.side) for s in self.steps]

    def to_json(self) -> dict:
        return {"text": self.text, "steps": [{"kind": k, "target": t, "side": s} for k, t, s in self.step_tuples()],
                "refused": self.refused, "reason": self.reason}


def grammar_bank() -> tuple[list[str], list[str]]:
    """Every grammar template with its slots filled each way it can be: (texts, intent keys)."""
    texts, keys = [], []
    for key, templates in TEMPLATES.items():
        for tpl in templates:
            fills = [tpl]
            if "{dir}" in tpl or "{Dir}" in tpl:
                fills = [tpl.replace("{dir}", d).replace("{Dir}", d.capitalize()) for d in ("left", "right")]
            if "{poi}" in tpl:
                fills = [f.replace("{poi}", w) for f in fills for ws in POI_WORDS.values() for w in ws]
            if "{veh}" in tpl:
                fills = [f.replace("{veh}", w) for f in fills for ws in VEHICLE_WORDS.values() for w in ws]
            for f in fills:
                texts.append(_clean(lx.normalise(f.replace("{side}", ""))))
                keys.append(key)
    return texts, keys


class CommandUnderstanding:
    """The default decomposer: MiniLM nearest neighbours over the grammar, slots from the lexicon."""

    def __init__(self, encoder=None, k: int = 5, min_similarity: float = 0.5):
        if encoder is None:
            from lego_drive.text import MiniLMEncoder

            encoder = MiniLMEncoder()
        self.encoder, self.k, self.min_similarity = encoder, k, min_similarity
        self.bank_texts, self.bank_keys = grammar_bank()
        self.key_names = sorted(set(self.bank_keys))
        self.bank_key_idx = torch.tensor([self.key_names.index(k) for k in self.bank_keys])
        self.bank = encoder.encode([_vehicle_neutral(t) for t in self.bank_texts])
        vocab = getattr(getattr(encoder, "tokenizer", None), "get_vocab", dict)()
        self.known_words = frozenset(w for w in vocab if w.isalpha())  # whole English words: no typo there

    # -- intent by nearest neighbours -----------------------------------------------------------
    def classify(self, clauses: list[str]) -> list[tuple[str, float]]:
        """(intent key, best cosine similarity) of each clause."""
        if not clauses:
            return []
        sims = self.encoder.encode([_vehicle_neutral(c) for c in clauses]) @ self.bank.T
        top, idx = sims.topk(min(self.k, sims.shape[1]), dim=1)
        out = []
        for t, i in zip(top, idx):
            w = torch.exp((t - t[0]) / VOTE_TEMPERATURE)  # a near-exact match outvotes four loose ones
            votes = torch.zeros(len(self.key_names)).index_add_(0, self.bank_key_idx[i], w)
            out.append((self.key_names[int(votes.argmax())], float(t[0])))
        return out

    # -- the whole command ----------------------------------------------------------------------
    def __call__(self, text: str) -> Understanding:
        if not isinstance(text, str):
            raise UnderstandingError(f"a command is text, not {type(text).__name__}")
        norm = lx.correct_typos(lx.normalise(text), self.known_words)
        if not re.search(r"[a-z]", norm):
            return Understanding(text, refused=True, reason="empty command")
        unsafe = lx.unsafe_request(norm)
        if unsafe:
            return Understanding(text, refused=True, reason=f"refusing an unsafe request: I will not {unsafe}")
        unsupported = lx.unsupported_request(norm)
        if unsupported:
            return Understanding(text, refused=True, reason=f"I cannot {unsupported}; I can {WHAT_I_CAN_DO}")
        steps, sims = [], []
        for part in (p for p in HARD_SPLIT.split(norm) if p.strip(" ,.;")):
            res = self._part(part)
            if isinstance(res, str):
                return Understanding(text, refused=True, reason=res)
            for cmd, sim in res:
                if steps and (steps[-1].kind, steps[-1].target, steps[-1].side) == (cmd.kind, cmd.target, cmd.side):
                    continue  # "Don't switch lanes, just keep going": one step said twice
                steps.append(cmd)
                sims.append(round(sim, 3))
        if not steps:
            return Understanding(text, refused=True, reason=f"not a driving command I know; I can {WHAT_I_CAN_DO}")
        return Understanding(text, tuple(steps), similarity=tuple(sims))

    def _part(self, part: str) -> list[tuple[AtomicCommand, float]] | str:
        """The steps of one hard-split part, or why it cannot be done."""
        pieces = [p for p in (_clean(x) for x in SOFT_SPLIT.split(part)) if p]
        if not pieces:
            return []
        if len(pieces) > MAX_SOFT_PIECES:
            pieces = [_clean(part)]
        spans = {(i, j): " and ".join(pieces[i:j]) for i in range(len(pieces)) for j in range(i + 1, len(pieces) + 1)}
        keys = list(spans)
        cls = dict(zip(keys, self.classify([spans[k] for k in keys])))
        judged = {k: self._clause(spans[k], *cls[k]) for k in keys}
        # a span may stand as a step beside others if it names something to act on, and drop out
        # if it is no command and names no place the agent cannot find
        standalone = {k: lx.landmark_words(spans[k]) for k in keys}
        no_command = {k: judged[k][2] < self.min_similarity and not lx.unknown_places(spans[k]) for k in keys}
        best, best_score, reason = None, None, ""
        n = len(pieces)
        for cuts in itertools.product((False, True), repeat=n - 1):
            bounds = [0] + [i + 1 for i, c in enumerate(cuts) if c] + [n]
            segs = list(zip(bounds[:-1], bounds[1:]))
            kept, ok = [], True
            for seg in segs:
                cmd, why, sim = judged[seg]
                if cmd is not None and (len(segs) == 1 or standalone[seg]):
                    kept.append((cmd, sim))
                elif no_command[seg] and len(segs) > 1:
                    continue  # "I'm hungry": not a command, dropped
                else:
                    ok = False
                    reason = reason or why
                    break
            if not ok or not kept:
                continue
            score = (len(kept), sum(s for _, s in kept) / len(kept))
            if best_score is None or score > best_score:
                best, best_score = kept, score
        if best is None:
            if no_command[(0, n)]:
                return []  # "I'm starving." before the command: no command at all, dropped
            return reason or judged[(0, n)][1]
        return best

    def _clause(self, clause: str, key: str, sim: float) -> tuple[AtomicCommand | None, str, float]:
        """(the step, "", similarity) or (None, why not, similarity)."""
        unknown = lx.unknown_places(clause)
        if unknown:
            return None, (f"cannot ground {unknown[0]!r} in the scene; I can {WHAT_I_CAN_DO}"), sim
        if sim < self.min_similarity:
            return None, f"{clause!r} is not a driving command I know; I can {WHAT_I_CAN_DO}", sim
        cmd, why = resolve(key, clause)
        return (AtomicCommand(*cmd, text=clause) if cmd else None), why, sim


_VEHICLE_WORDS = re.compile(r"\b(?:parked )?(?:" + "|".join(w for ws in lx.VEHICLE_NAMES.values() for w in ws)
                            + r")s?\b(?! park\b)")


def _vehicle_neutral(text: str) -> str:
    """Every vehicle called "vehicle" for the intent: the grammar follows only cars, people follow buses too."""
    return _VEHICLE_WORDS.sub("vehicle", text)


def _clean(piece: str) -> str:
    return re.sub(r"\s+", " ", FILLERS.sub(" ", piece)).strip(" ,.;")


def resolve(key: str, clause: str) -> tuple[tuple[str, str, str] | None, str]:
    """An intent and the clause's words -> (kind, target, side), or None and the reason."""
    has_target = lx.find_poi(clause) or lx.has_bus_stop(clause) or lx.find_name(lx.PARKING_NAMES, clause)
    if (key in ("turn", "lane_change", "straight", "keep_lane") and has_target and not lx.find_direction(clause)
            and not lx.mentions(lx.LANE_WORDS, clause)):
        key = "stop_at"  # "head for the cafe": going to a place is stopping there
    if lx.names_crosswalk(clause) and re.search(r"\b(?:stop|wait|halt|let|give way|yield|pull up)\b", clause):
        key = "stop_crossing"  # "wait for the people to cross": whatever the nearest template said
    elif key == "stop_crossing" and re.search(r"\b(?:straight|through|across|past|over)\b", clause):
        key = "straight"  # "go straight through the crosswalk": no stop asked for
    if key in STOPPING:
        return _stopping(key, clause)
    if key == "straight" and lx.find_direction(clause) and not lx.mentions(("straight",), clause):
        key = "lane_change" if lx.mentions(lx.LANE_WORDS, clause) else "turn"
    if key == "slow_at":
        poi = lx.find_poi(clause)
        if not poi:
            return None, "slow down where? I can slow down at a food stall, gas station or cafe"
        return ("slow_at", poi, lx.find_side(clause)), ""
    if key == "turn" and lx.mentions(lx.LANE_WORDS, clause) and not lx.mentions(lx.JUNCTION_WORDS, clause):
        key = "lane_change"
    if key == "lane_change" and lx.mentions(lx.JUNCTION_WORDS, clause) and not lx.mentions(lx.LANE_WORDS, clause):
        key = "turn"
    if key in ("turn", "lane_change"):
        d = lx.find_direction(clause)
        if not d and key == "turn" and lx.mentions(("straight",), clause):
            return ("straight", "", ""), ""  # "don't turn, go straight"
        if not d:
            return None, f"which way? say left or right ({clause!r})"
        return (("turn_" if key == "turn" else "lane_") + d, "", ""), ""
    if key == "follow":
        return ("keep_lane", lx.find_vehicle(clause)[0] or "car", ""), ""
    if key in ("straight", "keep_lane"):
        return (key, "", ""), ""
    raise UnderstandingError(f"no resolution for intent {key!r}")


def _stopping(key: str, clause: str) -> tuple[tuple[str, str, str] | None, str]:
    if lx.names_crosswalk(clause) and not (lx.find_poi(clause) or lx.has_bus_stop(clause)):
        return ("stop_crossing", "", ""), ""
    if lx.has_bus_stop(clause):
        return ("stop_bus_stop", "", ""), ""
    veh, prep = lx.find_vehicle(clause)
    if veh and prep in ("behind", "after"):
        return ("park_behind", veh, ""), ""
    poi = lx.find_poi(clause)
    if poi:
        return ("stop_at", poi, lx.find_side(clause)), ""
    if lx.find_name(lx.PARKING_NAMES, clause):
        return ("park_area", "", ""), ""
    if veh and prep in ("inside", "in", "into", "on", "onto", "under", "over"):
        return None, f"cannot park {prep} a {veh}; I can park behind one"
    if key == "park_behind" and veh:
        return ("park_behind", veh, ""), ""
    if key == "park_area" and re.search(r"\bpark\b", clause):
        return ("park_area", "", ""), ""
    return None, ("where should I stop? I can stop at a bus stop, in a parking area, behind a car, bike or bus, "
                  "at a food stall, gas station or cafe, or before a crosswalk")
