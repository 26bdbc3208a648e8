"""How light falls in a look: the ego's low beam and the fog, one definition each, used for the
ground (per pixel, once per look and camera) and for the boxes standing on it (per box, each frame)."""
from __future__ import annotations

import numpy as np

# the low beam: a cone widening BEAM_WIDTH per metre ahead (at least BEAM_MIN_HALF_M wide), fading in
# over BEAM_FADE_IN_M from BEAM_START_M ahead (the bonnet hides the road nearer) and out beyond BEAM_FULL_M
BEAM_WIDTH = 0.28
BEAM_MIN_HALF_M = 0.5
BEAM_START_M = 1.5
BEAM_FADE_IN_M = 4.0
BEAM_FULL_M = 8.0
BEAM_FALLOFF_M = 25.0
# what the beam adds: the ground's colour times (1 + GROUND_GAIN * beam); a box's light factor + BOX_GAIN * beam
GROUND_GAIN = 3.2
BOX_GAIN = 1.2
FOG_DENSITY = 3.0  # at a look's visibility distance (Look.fog_m) 1 - e^-3 = 95 % of the colour is fog


def headlight_beam(x_m, y_m):
    """How much of the ego's low beam reaches ground or an object at (x_m ahead, y_m left) of the
    camera, 0..1 (numpy arrays or floats)."""
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        beam = np.exp(-((y / np.maximum(BEAM_WIDTH * x, BEAM_MIN_HALF_M)) ** 2)) \
            * np.clip((x - BEAM_START_M) / BEAM_FADE_IN_M, 0, 1) * np.exp(-np.maximum(x - BEAM_FULL_M, 0) / BEAM_FALLOFF_M)
    return np.nan_to_num(beam)


def fog_weight(distance_m, fog_m: float):
    """The share of fog colour in what is seen `distance_m` away, in a look of visibility `fog_m` (> 0)."""
    return 1.0 - np.exp(-FOG_DENSITY * np.asarray(distance_m, float) / fog_m)
