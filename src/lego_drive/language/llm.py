"""An LLM decomposer: the same contract as `CommandUnderstanding`, with a language model behind it.

No model ships and nothing is downloaded: the caller hands in `complete(prompt) -> str`, a
function that queries whatever model they run (a local llama.cpp server, an API client). The
reply must be JSON; it is checked against `lego_protocol.commands` (kinds, targets, sides) and a reply
that is not valid is a refusal, never a drive somewhere arbitrary. Unsafe requests are refused
before the model is asked: safety is not delegated to it.
"""
from __future__ import annotations

import json
from typing import Callable

from lego_protocol.commands import KINDS, NEEDS_TARGET, TARGETS_OF_KIND, AtomicCommand
from lego_drive.language import lexicon as lx
from lego_drive.language.understand import Understanding

FEW_SHOT_PROMPT = """You turn a passenger's driving command into atomic steps for a self-driving car.
Reply with JSON only: {{"steps": [{{"kind": ..., "target": ..., "side": ...}}], "refused": false, "reason": ""}}.
kinds: keep_lane, lane_left, lane_right, turn_left, turn_right, straight, stop_bus_stop,
park_area, park_behind, stop_at, slow_at, stop_crossing (stop before the next crosswalk).
target: "" or, for park_behind, one of car, bike, bus; for stop_at and slow_at one of
food_stall, gas_station, cafe; for keep_lane a vehicle (car, bike, bus) means follow it.
side: "", "left" or "right" (which side of the road the target is on, if said).
Refuse (steps [], refused true, reason) anything that is not a driving command, that names a
place or object not in the lists above, or that is unsafe.

Command: Switch to the left lane and then stop at the coffee shop on the right
{{"steps": [{{"kind": "lane_left", "target": "", "side": ""}}, {{"kind": "stop_at", "target": "cafe", "side": "right"}}], "refused": false, "reason": ""}}
Command: Tuck in behind that bicycle
{{"steps": [{{"kind": "park_behind", "target": "bike", "side": ""}}], "refused": false, "reason": ""}}
Command: Keep a safe gap to the car ahead
{{"steps": [{{"kind": "keep_lane", "target": "car", "side": ""}}], "refused": false, "reason": ""}}
Command: Park on the roof
{{"steps": [], "refused": true, "reason": "cannot ground 'the roof' in the scene"}}
Command: {command}
"""


class LLMDecomposer:
    """`complete(prompt) -> reply text`; the prompt is `FEW_SHOT_PROMPT` with the command filled in."""

    def __init__(self, complete: Callable[[str], str], prompt: str = FEW_SHOT_PROMPT):
        self.complete, self.prompt = complete, prompt

    def __call__(self, text: str) -> Understanding:
        norm = lx.normalise(text) if isinstance(text, str) else ""
        if not norm:
            return Understanding(text, refused=True, reason="empty command")
        unsafe = lx.unsafe_request(norm)
        if unsafe:
            return Understanding(text, refused=True, reason=f"refusing an unsafe request: I will not {unsafe}")
        reply = self.complete(self.prompt.format(command=text.strip()))
        return parse_reply(text, reply)


def parse_reply(text: str, reply: str) -> Understanding:
    """A model's JSON reply -> Understanding; anything malformed or outside the command set is a refusal."""
    try:
        start, end = reply.index("{"), reply.rindex("}") + 1
        data = json.loads(reply[start:end])
    except (ValueError, AttributeError):
        return Understanding(text, refused=True, reason="the language model's reply is not JSON")
    if not isinstance(data, dict):
        return Understanding(text, refused=True, reason="the language model's reply is not a JSON object")
    if data.get("refused"):
        return Understanding(text, refused=True, reason=str(data.get("reason") or "refused by the language model"))
    steps = []
    for s in data.get("steps") or []:
        if not isinstance(s, dict):
            return Understanding(text, refused=True, reason=f"malformed step {s!r} from the language model")
        kind, target, side = str(s.get("kind", "")), str(s.get("target") or ""), str(s.get("side") or "")
        if kind not in KINDS:
            return Understanding(text, refused=True, reason=f"the language model gave an unknown kind {kind!r}")
        if target and target not in TARGETS_OF_KIND.get(kind, ()):
            return Understanding(text, refused=True, reason=f"target {target!r} is not one {kind} can have")
        if kind in NEEDS_TARGET and not target:
            return Understanding(text, refused=True, reason=f"{kind} needs a target")
        if side not in ("", "left", "right"):
            return Understanding(text, refused=True, reason=f"side {side!r} is not left or right")
        steps.append(AtomicCommand(kind, target, side, text=text))
    if not steps:
        return Understanding(text, refused=True, reason="the language model found no steps")
    return Understanding(text, tuple(steps))
