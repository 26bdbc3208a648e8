"""The one definition of the low beam and the fog (cosim.lighting) that ground and boxes share."""
import numpy as np
import pytest

from cosim.lighting import BEAM_START_M, fog_weight, headlight_beam


def test_the_beam_lights_the_road_ahead_not_behind_the_bonnet_or_beside_the_car():
    assert headlight_beam(-5.0, 0.0) == 0.0 and headlight_beam(BEAM_START_M, 0.0) == 0.0
    assert headlight_beam(10.0, 0.0) == pytest.approx(np.exp(-2.0 / 25.0))  # full on axis, fading past 8 m
    assert headlight_beam(10.0, 0.0) > headlight_beam(10.0, 2.0) > headlight_beam(10.0, 6.0)
    assert headlight_beam(60.0, 0.0) < 0.2 * headlight_beam(10.0, 0.0)
    grid = headlight_beam(np.array([[0.0, 10.0], [np.nan, 20.0]]), np.zeros((2, 2)))
    assert grid.shape == (2, 2) and np.isfinite(grid).all()  # pixels above the horizon: no light, no NaN


def test_fog_hides_95_percent_at_the_visibility_distance():
    assert fog_weight(0.0, 60.0) == 0.0
    assert fog_weight(60.0, 60.0) == pytest.approx(1 - np.exp(-3.0))
    assert fog_weight(np.inf, 60.0) == 1.0
