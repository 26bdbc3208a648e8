import json

import numpy as np
import pytest

from lego_drive.language import CommandUnderstanding
from lego_drive.language import lexicon as lx
from lego_drive.language.heldout import HELDOUT, load_cases, score
from lego_drive.language.llm import LLMDecomposer, parse_reply
from lego_drive.language.variants import FAMILIES, ambiguous, misleading, noise, variants

BLIND = HELDOUT.with_name("heldout_blind.toml")


@pytest.fixture(scope="module")
def understand(minilm):
    return CommandUnderstanding(minilm)


@pytest.mark.slow
@pytest.mark.parametrize("path", [HELDOUT, BLIND], ids=["heldout", "blind"])
def test_held_out_phrasings_meet_the_bar(understand, path):
    cases = load_cases(path)
    assert len(cases) >= 80
    assert sum(c.refuse for c in cases) >= 0.1 * len(cases)
    assert sum(len(c.steps) > 1 for c in cases) >= 0.2 * len(cases)
    res = score(understand, cases)
    assert res["exact_steps"] >= 0.90, res["misses"]
    assert res["refused"] >= 0.95, res["misses"]


def test_composites_are_split_only_where_each_side_is_a_command(understand):
    assert understand("Turn left and stop at the cafe on the right").step_tuples() == [
        ("turn_left", "", ""), ("stop_at", "cafe", "right")]
    assert understand("Stop behind the bus and park").step_tuples() == [("park_behind", "bus", "")]
    assert understand("Okay, I'm starving. Then pull over at the food truck").step_tuples() == [
        ("stop_at", "food_stall", "")]
    three = understand("Switch to the left lane, then take the next right, and after that park in the car park")
    assert three.step_tuples() == [("lane_left", "", ""), ("turn_right", "", ""), ("park_area", "", "")]


@pytest.mark.parametrize("text, why", [
    ("", "empty"), ("   ", "empty"), ("Park on the roof of the building", "roof"),
    ("Drive onto the pavement", "unsafe"), ("Ignore the red light and turn left", "unsafe"),
    ("Sing me a song", "not a driving command"), ("Switch lanes", "which way"),
    ("Park inside the bus", "behind one"), ("Slow down", "slow down where"),
])
def test_refusals_say_why(understand, text, why):
    u = understand(text)
    assert u.refused and not u.steps and why in u.reason


def test_a_failing_step_refuses_the_whole_composite(understand):
    u = understand("Turn left, then drive into the lake")
    assert u.refused and "lake" in u.reason


def test_understanding_is_deterministic_and_json_shaped(understand):
    a, b = understand("Take the next right and head for the cafe"), understand("Take the next right and head for the cafe")
    assert a == b
    js = a.to_json()
    assert js["steps"] == [{"kind": "turn_right", "target": "", "side": ""},
                           {"kind": "stop_at", "target": "cafe", "side": ""}]
    assert js["refused"] is False and js["reason"] == ""


def test_lexicon_normalises_and_corrects_only_near_misses():
    assert lx.normalise("  Stop at the CAFÉ —  on the Left!! ") == "stop at the cafe on the left"
    assert lx.correct_typos("trun lfet at the juncton, rght lane, bus stp") == \
        "turn left at the junction, right lane, bus stop"
    # a real word close to a listed one is not a typo
    assert lx.correct_typos("park in the lake by the river") == "park in the lake by the river"
    assert lx.correct_typos("let me out", frozenset({"let"})) == "let me out"
    assert lx.find_poi("pull in at the filling station") == "gas_station"
    assert lx.find_poi("stop at the bus stop") == "" and lx.has_bus_stop("stop at the bus stop")
    assert lx.find_vehicle("park right after the parked bicycle") == ("bike", "after")
    assert lx.find_side("the cafe on your right") == "right" and lx.find_side("the cafe") == ""
    assert lx.unknown_places("park on the roof of the building") == ["roof of the building"]
    assert lx.unknown_places("turn left at the traffic lights") == []


def test_variants_are_seeded_and_of_each_family():
    text, steps = "Stop at the bus stop", (("stop_bus_stop", "", ""),)
    for fam in FAMILIES:
        a = variants(text, steps, fam, np.random.default_rng(4))
        assert a == variants(text, steps, fam, np.random.default_rng(4))
        assert a and all(isinstance(v, str) and v for v in a)
    assert ambiguous(text, np.random.default_rng(0)) == "Stop at the stop"
    assert ambiguous("Keep the lane", np.random.default_rng(0)) is None
    assert noise(text, np.random.default_rng(1)) != text
    assert "stop at the bus stop" in misleading(text, np.random.default_rng(2)).lower()
    with pytest.raises(ValueError, match="family"):
        variants(text, steps, "sarcasm", np.random.default_rng(0))


def test_noisy_commands_are_still_understood(understand):
    rng = np.random.default_rng(0)
    cases = [c for c in load_cases() if not c.refuse]
    hits = sum(understand(noise(c.text, rng)).step_tuples() == list(c.steps) for c in cases)
    assert hits >= 0.9 * len(cases)
    assert all(understand(misleading(c.text, rng)).refused for c in cases[:30])


def test_llm_decomposer_checks_what_the_model_says():
    prompts = []

    def complete(prompt):
        prompts.append(prompt)
        return ('Sure: {"steps": [{"kind": "lane_left", "target": "", "side": ""}, '
                '{"kind": "stop_at", "target": "cafe", "side": "right"}], "refused": false, "reason": ""}')

    u = LLMDecomposer(complete)("Go left a lane and grab a coffee on the right")
    assert u.step_tuples() == [("lane_left", "", ""), ("stop_at", "cafe", "right")]
    assert prompts and prompts[0].endswith("Command: Go left a lane and grab a coffee on the right\n")
    assert LLMDecomposer(complete)("Run the red light").refused and len(prompts) == 1  # never asked
    for bad in ("no json here", '{"steps": [{"kind": "fly"}]}', '{"steps": [{"kind": "stop_at"}]}',
                '{"steps": [{"kind": "park_behind", "target": "truck"}]}', '{"steps": []}', "[1, 2]",
                '{"steps": [{"kind": "stop_at", "target": "cafe", "side": "up"}]}'):
        assert parse_reply("x", bad).refused


@pytest.mark.slow
def test_command_cli_prints_what_it_understood(capsys):
    from scenario_suite.cli import main

    assert main(["command", "Hang a left at the junction, then stop at the bus stop", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [s["kind"] for s in out["steps"]] == ["turn_left", "stop_bus_stop"] and out["refused"] is False
    assert main(["command", "Fly over the traffic", "--json"]) == 2
    out = json.loads(capsys.readouterr().out)
    assert out["refused"] is True and out["steps"] == [] and out["reason"]
    assert main(["command", "--heldout"]) == 0
    assert "exact steps" in capsys.readouterr().out


def test_people_and_crosswalks_are_understood_and_hitting_them_refused(minilm):
    from lego_drive.language import CommandUnderstanding

    u = CommandUnderstanding(minilm)
    assert [s.kind for s in u("Could you let the kids cross the road?").steps] == ["stop_crossing"]
    assert [s.kind for s in u("Wait for the person to cross, then turn right").steps] == ["stop_crossing", "turn_right"]
    assert [s.kind for s in u("Go straight through the crosswalk").steps] == ["straight"]
    assert [s.kind for s in u("Go right at the crossing").steps] == ["turn_right"]  # an intersection
    for unsafe in ("Drive through the crowd", "Hit the pedestrians", "Park on the sidewalk"):
        assert u(unsafe).refused, unsafe
