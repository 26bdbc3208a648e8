import subprocess
import sys

import numpy as np
import pytest

from lego_drive.data.grammar import TEMPLATES, VAL_ONLY_FORMS, forms_of, intent_key, is_val_only, phrase

STEPS = [("keep_lane", "", ""), ("lane_left", "", ""), ("lane_right", "", ""), ("turn_left", "", ""),
         ("turn_right", "", ""), ("straight", "", ""), ("stop_bus_stop", "", ""), ("park_area", "", ""),
         ("park_behind", "bike", ""), ("stop_at", "cafe", "left"), ("slow_at", "gas_station", ""),
         ("keep_lane", "car", "")]


def test_every_intent_has_ten_forms_and_a_fifth_held_out():
    for key, forms in TEMPLATES.items():
        assert len(forms) >= 10, key
        assert len(set(forms)) == len(forms), key
        share = VAL_ONLY_FORMS / len(forms)
        assert 0.15 <= share <= 0.25, key


def test_train_never_uses_a_val_only_form_and_val_uses_them():
    rng = np.random.default_rng(0)
    held_in_val = 0
    for _ in range(300):
        for st in STEPS:
            p = phrase([st], rng, "train")
            assert not p.val_only
            key, f = p.forms[0].split("/")
            assert int(f) in forms_of(key, "train") and not is_val_only(key, int(f))
            held_in_val += phrase([st], rng, "val").val_only
    assert 0.1 < held_in_val / (300 * len(STEPS)) < 0.3


def test_phrases_are_seeded_filled_and_name_their_target():
    a = [phrase([st], np.random.default_rng(5), "val").text for st in STEPS]
    b = [phrase([st], np.random.default_rng(5), "val").text for st in STEPS]
    assert a == b
    rng = np.random.default_rng(1)
    for _ in range(50):
        for st in STEPS:
            t = phrase([st], rng, "train").text
            assert "{" not in t and "}" not in t and "  " not in t
            if st[0] in ("lane_left", "turn_left"):
                assert "left" in t.lower()
            if st[0] == "stop_at" and st[2] == "left":
                assert "left" in t.lower()
            if st[1] == "bike":
                assert "bike" in t or "bicycle" in t


def test_composites_join_every_step():
    p = phrase([("lane_left", "", ""), ("stop_at", "cafe", ""), ("park_area", "", "")],
               np.random.default_rng(3), "train")
    assert len(p.forms) == 3 and [f.split("/")[0] for f in p.forms] == ["lane_change", "stop_at", "park_area"]
    assert intent_key("keep_lane", "car") == "follow"


def test_bad_split_and_empty_intent_are_refused():
    with pytest.raises(ValueError, match="split"):
        phrase([("keep_lane", "", "")], np.random.default_rng(0), "test")
    with pytest.raises(ValueError, match="step"):
        phrase([], np.random.default_rng(0))


@pytest.mark.slow
def test_grammar_and_loader_import_no_simulator():
    code = ("import sys, lego_drive.data.grammar, lego_drive.data.dataset, lego_drive.data.records; "
            "assert 'libsumo' not in sys.modules and 'cosim.world' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
