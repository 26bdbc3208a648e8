"""The solid things of a town and of its traffic, as boxes: what the renderer draws, and (for the
town's) what the world's collision test hits. Built once per town (`StaticScene.solids`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim import labels as L
from lego_protocol import geometry as geo

# kind: (length_m along the road, depth_m, height_m)
POI_SIZES = {"food_stall": (3.5, 2.5, 2.6), "gas_station": (16.0, 10.0, 5.0), "cafe": (10.0, 8.0, 4.0)}
DEFAULT_POI_SIZE = (4.0, 4.0, 3.0)
VEHICLE_COLOURS = {"car": [(40, 40, 170), (150, 150, 150), (160, 90, 30), (30, 30, 30), (210, 210, 210),
                           (40, 120, 200)],
                   "van": [(225, 225, 225)], "bus": [(150, 80, 20)], "bike": [(40, 140, 40)]}
PERSON_COLOURS = [(40, 40, 200), (200, 120, 40), (60, 160, 60), (30, 30, 30), (220, 220, 220), (0, 170, 230)]
POI_STYLE = {  # kind: (body colour, roof/accent colour)
    "food_stall": ((40, 40, 200), (235, 235, 235)),
    "gas_station": ((225, 225, 225), (30, 160, 240)),
    "cafe": ((70, 110, 160), (190, 220, 235)),
}


@dataclass
class Box:
    centre: np.ndarray  # (2,) world
    z0: float
    yaw: float
    length: float
    width: float
    height: float
    colour: tuple
    label: int
    tl: tuple | None = None  # (tl_id, link index) for a signal's lamps
    signal: str = ""  # a signal lamp's colour (r, y, g): drawn only while its signal shows it
    glow: str = ""  # "on": a light, always lit (brake lights); "lamps": lit in looks with lamps on



def town_solids(scene) -> list[list[Box]]:
    """Every solid thing of a town (a StaticScene) as groups of boxes: bus shelters with their sign pole,
    POI buildings (a food stall's counter and awning, a gas station's pumps, canopy and kiosk, a cafe),
    and one signal mast per controlled approach."""
    nm = scene.netmap
    objs: list[list[Box]] = []
    for lm in scene.landmarks:
        if lm.kind == "bus_stop":
            ln = nm.lanes[lm.lane_id]
            kerb = nm.kerb_sign * np.array([-math.sin(lm.yaw_rad), math.cos(lm.yaw_rad)])
            c = lm.centre + (ln.width_m / 2 + 1.6) * kerb
            objs.append([Box(c, 0.0, lm.yaw_rad, 4.0, 1.4, 2.5, (170, 140, 60), L.SHELTER),
                         Box(c + 2.6 * np.array([math.cos(lm.yaw_rad), math.sin(lm.yaw_rad)]), 0.0, lm.yaw_rad,
                             0.25, 0.25, 3.0, (20, 180, 230), L.SHELTER)])
        elif lm.kind in POI_STYLE:
            body, accent = POI_STYLE[lm.kind]
            label = L.POI_LABEL[lm.kind]
            length, depth, height = POI_SIZES[lm.kind]
            c, y = lm.centre, lm.yaw_rad
            if lm.kind == "food_stall":
                objs.append([Box(c, 0.0, y, length, depth, height * 0.75, body, label),
                             Box(c, height * 0.75, y, length + 0.6, depth + 0.8, 0.25, accent, label)])
            elif lm.kind == "gas_station":
                parts = [Box(c, height - 0.8, y, length, depth, 0.8, accent, label)]
                for sx in (-0.4, 0.4):
                    for sy in (-0.35, 0.35):
                        off = geo.rot(y) @ np.array([sx * length, sy * depth])
                        parts.append(Box(c + off, 0.0, y, 0.4, 0.4, height - 0.8, body, label))
                back = c + geo.rot(y) @ np.array([0.0, math.copysign(depth * 0.5 + 3.0, 1.0)])
                parts.append(Box(back, 0.0, y, 8.0, 4.0, 3.0, body, label))
                objs.append(parts)
            else:
                objs.append([Box(c, 0.0, y, length, depth, height, body, label),
                             Box(c, height, y, length * 0.9, depth * 0.9, 0.6, accent, label)])
    # one traffic light per controlled approach lane, at the right kerb before the stop line
    for lane_id, links in nm.links.items():
        tl_links = [lk for lk in links if lk.tl_id]
        if not tl_links:
            continue
        ln = nm.lanes[lane_id]
        sibs = nm.car_lanes_of_edge(ln.edge_id)
        # a signalised bike, bus or tram lane gets no mast of its own; the car lanes' kerb-side one does
        if lane_id not in sibs or ln.index != min(nm.lanes[s].index for s in sibs):
            continue
        lk = next((k for k in tl_links if k.direction == "s"), tl_links[0])
        p, h = nm.point_on_lane(lane_id, ln.length_m - 1.0, nm.kerb_sign * (ln.width_m / 2 + 0.8))
        objs.append(signal_head(p, h, (lk.tl_id, lk.tl_index)))
    return objs


SIGNAL_COLOURS = {"r": (30, 30, 235), "y": (30, 200, 245), "g": (80, 220, 60)}


def signal_head(p: np.ndarray, heading: float, tl: tuple) -> list[Box]:
    """A mast at `p` with a head facing the traffic that comes along `heading`: a dark housing and
    three lamps (red on top), of which the renderer lights the one the signal shows."""
    toward = -np.array([math.cos(heading), math.sin(heading)]) * 0.2
    parts = [Box(p, 0.0, heading, 0.18, 0.18, 3.2, (40, 40, 40), L.TRAFFIC_LIGHT),
             Box(p, 3.2, heading, 0.35, 0.4, 0.95, (25, 25, 25), L.TRAFFIC_LIGHT)]
    for k, colour in enumerate("ryg"):
        parts.append(Box(p + toward, 3.85 - 0.3 * k, heading, 0.06, 0.26, 0.24, SIGNAL_COLOURS[colour],
                         L.TRAFFIC_LIGHT, tl=tl, signal=colour))
    return parts


def footprints(objects: list[list[Box]]) -> tuple[list[str], np.ndarray]:
    """What a car can hit of the static scene's `objects`: the names (bus_shelter, traffic_light,
    cafe, ...) and ground-level footprints (M, 4, 2) of the solid parts the renderer draws (a gas
    station's canopy is driven under; its pillars are not)."""
    names, corners = [], []
    for obj in objects:
        for b in obj:
            if b.z0 < 0.5 and b.height >= 0.5:
                names.append(L.NAMES.get(b.label, "static"))
                corners.append(geo.box_corners(b.centre[0], b.centre[1], b.yaw, b.length, b.width))
    return names, np.array(corners).reshape(-1, 4, 2)


STRIDE_M = 1.4  # a walking step pair: the legs' phase is the distance walked along the heading


def _body(c: np.ndarray, yaw: float, h: float, scale: float, shirt: tuple, label: int, phase: float | None,
          z0: float = 0.0) -> list[Box]:
    """Two legs (apart by `phase` of the stride; together if None), a body, a head."""
    fwd = np.array([math.cos(yaw), math.sin(yaw)])
    side = np.array([-fwd[1], fwd[0]]) * 0.09 * scale
    swing = 0.0 if phase is None else 0.17 * math.sin(phase)
    legs = [Box(c + sgn * side + sgn * swing * fwd, z0, yaw, 0.16, 0.13 * scale, 0.47 * h, (60, 50, 45), label)
            for sgn in (-1, 1)]
    return legs + [Box(c, z0 + 0.47 * h, yaw, 0.26, 0.44 * scale, 0.36 * h, shirt, label),
                   Box(c, z0 + 0.84 * h, yaw, 0.2, 0.2, 0.16 * h, (120, 160, 210), label)]


def person_boxes(p, colour_pick: int) -> list[Box]:
    """A person (a VehicleState of class "pedestrian"): legs (striding while they walk), a body in
    one of a few clothing colours, a head; people differ a little in height."""
    scale = 0.92 + 0.04 * (colour_pick % 5)
    shirt = PERSON_COLOURS[colour_pick % len(PERSON_COLOURS)]
    phase = None
    if p.speed_mps > 0.2:
        phase = 2 * math.pi * (p.x_m * math.cos(p.yaw_rad) + p.y_m * math.sin(p.yaw_rad)) / STRIDE_M
    return _body(np.array([p.x_m, p.y_m]), p.yaw_rad, p.height_m * scale, scale, shirt, L.PEDESTRIAN, phase)


def bike_boxes(v, colour: tuple) -> list[Box]:
    """A bicycle: two wheels and a frame; ridden (not parked), a rider on it (label `rider`)."""
    c = np.array([v.x_m, v.y_m])
    fwd = np.array([math.cos(v.yaw_rad), math.sin(v.yaw_rad)])
    half = v.length_m / 2 - 0.35
    parts = [Box(c + sgn * half * fwd, 0.0, v.yaw_rad, 0.66, 0.06, 0.66, (25, 25, 25), L.BIKE) for sgn in (-1, 1)]
    parts.append(Box(c, 0.45, v.yaw_rad, v.length_m - 0.9, 0.08, 0.45, colour, L.BIKE))
    if not v.parked:
        parts += [Box(c - 0.1 * fwd, 0.55, v.yaw_rad, 0.3, 0.36, 0.45, (60, 50, 45), L.RIDER),
                  Box(c, 1.0, v.yaw_rad, 0.42, 0.42, 0.55, PERSON_COLOURS[int(colour[0]) % len(PERSON_COLOURS)],
                      L.RIDER),
                  Box(c + 0.12 * fwd, 1.55, v.yaw_rad, 0.22, 0.22, 0.22, (40, 40, 40), L.RIDER)]
    return parts


BRAKING_MPS2 = -0.5  # decelerating harder than this lights the brake lights (standing in traffic too)


def vehicle_boxes(v, colour_pick: int, lamps: bool) -> list[Box]:
    """The boxes a vehicle (a VehicleState) is drawn as, with its brake lights while it brakes or
    stands in traffic and, with `lamps` (night, dusk, fog), its head- and tail-lights; a person as
    `person_boxes`, a bicycle as `bike_boxes`."""
    if v.cls == "pedestrian":
        return person_boxes(v, colour_pick)
    cols = VEHICLE_COLOURS.get(v.cls, VEHICLE_COLOURS["car"])
    col = cols[colour_pick % len(cols)]
    label = L.VEHICLE_LABEL.get(v.cls, L.CAR)
    c = np.array([v.x_m, v.y_m])
    fwd = np.array([math.cos(v.yaw_rad), math.sin(v.yaw_rad)])
    if v.cls == "car":
        parts = [Box(c, 0.15, v.yaw_rad, v.length_m, v.width_m, 0.75, col, label),
                 Box(c - 0.25 * fwd, 0.9, v.yaw_rad, v.length_m * 0.55, v.width_m * 0.85, 0.6,
                     tuple(0.55 * np.array(col) + 20), label)]
    elif v.cls == "bike":
        return bike_boxes(v, col)
    else:
        h = v.height_m
        parts = [Box(c, 0.3, v.yaw_rad, v.length_m, v.width_m, h - 0.3, col, label),
                 Box(c, h * 0.55, v.yaw_rad, v.length_m + 0.02, v.width_m + 0.02, h * 0.25,
                     (70, 50, 40), label)]
    braking = not v.parked and (v.accel_mps2 < BRAKING_MPS2 or v.speed_mps < 0.1)
    if lamps or braking:
        side = np.array([-fwd[1], fwd[0]]) * (v.width_m / 2 - 0.3)
        rear, front = c - fwd * (v.length_m / 2 + 0.02), c + fwd * (v.length_m / 2 + 0.02)
        tail = (30, 30, 255) if braking else (20, 20, 150)  # a brake light outshines a tail-light
        for sgn in (-1, 1):
            parts.append(Box(rear + sgn * side, 0.6, v.yaw_rad, 0.06, 0.35, 0.2, tail, label, glow="on"))
            if lamps:
                parts.append(Box(front + sgn * side, 0.55, v.yaw_rad, 0.06, 0.35, 0.18, (220, 250, 255), label,
                                 glow="on"))
    return parts
