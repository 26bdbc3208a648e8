"""Weather-like looks: colours, light and atmosphere. All colours BGR, 0-255."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Look:
    name: str
    sky_top: tuple
    sky_horizon: tuple
    ground_near: tuple
    ground_far: tuple
    road: tuple
    ambient: float  # multiplies every surface colour
    diffuse: float  # strength of the sun term on box faces
    fog_m: float = 0.0  # visibility distance (0: no fog)
    fog_colour: tuple = (200, 200, 200)
    headlights: bool = False  # the ego's low beam lights the road
    rain: bool = False
    tint: tuple = (1.0, 1.0, 1.0)  # per-channel multiplier (B, G, R)
    lamps: bool = False  # vehicles' head- and tail-lights and the street lamps are on
    wet: float = 0.0  # 0..1: how much the paved ground darkens and mirrors the sky


LOOKS = {
    "day": Look("day", (235, 170, 90), (245, 225, 200), (70, 140, 85), (110, 160, 120), (92, 92, 96), 0.75, 0.35),
    "dusk": Look("dusk", (120, 70, 70), (110, 160, 250), (50, 90, 70), (80, 110, 110), (80, 78, 82), 0.55, 0.25,
                 tint=(0.85, 0.92, 1.1), lamps=True),
    "night": Look("night", (30, 12, 8), (70, 45, 35), (18, 28, 20), (25, 32, 28), (45, 45, 48), 0.22, 0.05,
                  headlights=True, lamps=True),
    "fog": Look("fog", (205, 205, 200), (215, 215, 212), (110, 140, 115), (170, 180, 175), (105, 105, 108),
                0.7, 0.15, fog_m=60.0, fog_colour=(212, 212, 210), lamps=True),
    "rain": Look("rain", (150, 145, 140), (175, 172, 170), (60, 105, 70), (95, 120, 105), (70, 70, 74), 0.6, 0.12,
                 rain=True, fog_m=220.0, fog_colour=(170, 168, 166), wet=1.0),
}
LOOK_NAMES = tuple(LOOKS)


def get_look(name: str) -> Look:
    if name not in LOOKS:
        raise ValueError(f"unknown look/weather {name!r}; use one of {', '.join(LOOKS)}")
    return LOOKS[name]
