"""Absent commands: a place step drawn only for frames that do not show a place of its kind."""
import math

import pytest

from lego_drive.data.absent import ABSENT_BEYOND_M, PLACE_STEPS, absent_steps, draw_absent, landmark_range_m


def _lm(kind, x, y):
    return {"id": f"{kind}_1", "kind": kind, "x_m": x, "y_m": y,
            "footprint": [[x - 2, y - 2], [x + 2, y - 2], [x + 2, y + 2], [x - 2, y + 2]]}


def test_a_place_in_view_is_never_absent_and_one_beyond_the_grounding_range_is():
    rec = {"landmarks": [_lm("cafe", 30.0, 5.0), _lm("bus_stop", ABSENT_BEYOND_M + 20.0, 0.0)]}
    steps = absent_steps(rec)
    assert ("stop_at", "cafe", "") not in steps and ("slow_at", "cafe", "") not in steps
    assert ("stop_bus_stop", "", "") in steps  # shown, but too far to ground
    assert ("park_area", "", "") in steps and ("stop_at", "gas_station", "") in steps
    # the nearest corner counts: a long parking area reaching to 70 m is in view
    assert landmark_range_m(_lm("parking_area", 72.0, 0.0)) == pytest.approx(math.hypot(70.0, 2.0))
    near = {"landmarks": [_lm(k, 20.0, 0.0) for k in PLACE_STEPS]}
    assert absent_steps(near) == []


def test_absent_commands_are_seeded_one_per_frame_in_the_splits_own_wordings():
    recs = [{"landmarks": []}, {"landmarks": [_lm(k, 20.0, 0.0) for k in PLACE_STEPS]},
            {"landmarks": [_lm("cafe", 10.0, 3.0)]}] * 10
    a, b, c = draw_absent(recs, 0), draw_absent(recs, 0), draw_absent(recs, 1)
    assert a == b and a != c
    assert [i for i, _, _ in a] == [i for i in range(30) if i % 3 != 1]  # the frame showing every kind has none
    assert all(step[1] != "cafe" for i, step, _ in a if i % 3 == 2)
    assert len({t for _, _, t in a}) > 5  # worded as people phrase it, not one fixed sentence
    # the wording's forms are the split's: val may use the held-out ones, so it words them otherwise
    assert [t for _, _, t in draw_absent(recs, 0, split="val")] != [t for _, _, t in a]
