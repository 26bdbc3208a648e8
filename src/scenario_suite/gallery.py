"""A contact sheet: one frame of every town in every look, some with the goal mask overlaid, and a
last row of the real networks that ship inside the eclipse-sumo wheel."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from cosim.episode import TownAssets
from cosim.looks import LOOK_NAMES
from cosim.preview import preview
from sumo_scenarios import list_town_names

COMMANDS = {"grid": "Stop at the bus stop", "arterial": "Stop at the gas station",
            "highway": "Switch to the left lane", "suburb": "Park in the parking area",
            "village": "Park behind the bike in front", "downtown": "Stop at the cafe"}
TILE = (384, 288)
# (name, net inside the wheel's tools/game, look, command): one tile each in the last row
REAL_NETS = (("ingolstadt", "fkk_in/ingolstadt.net.xml.gz", "day", "Switch to the left lane"),
             ("braunschweig", "fokr_bs_demo/fokr_bs.net.xml.gz", "dusk", "Keep the lane"),
             ("berlin a10", "A10KW/osm.net.xml", "fog", "Switch to the right lane"),
             ("drt (osm)", "DRT/osm.net.xml", "night", "Turn right at the next intersection"),
             ("drt (osm)", "DRT/osm.net.xml", "rain", "Keep the lane"))


def _label(img, text, y, scale=0.5):
    cv2.putText(img, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)


def make_gallery(out: Path, seed: int = 0, traffic: str = "medium") -> np.ndarray:
    rows = []
    for town in list_town_names():
        assets = TownAssets.load(town)
        cmd = COMMANDS.get(town, "Keep the lane")
        tiles = []
        for j, look in enumerate(LOOK_NAMES):
            pv = preview(assets, cmd, traffic, look, seed=seed, approach_m=24.0)
            img = pv.frame.image.copy()
            if j % 2 == 0:  # the goal mask on every other look, so the plain frame is visible too
                m = pv.goal_mask > 0
                img[m] = (0.45 * img[m] + np.array([0, 140, 0])).astype(np.uint8)
                cnts, _ = cv2.findContours(pv.goal_mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
                cv2.drawContours(img, cnts, -1, (0, 255, 0), 1, cv2.LINE_AA)
            tile = cv2.resize(img, TILE, interpolation=cv2.INTER_AREA)
            _label(tile, f"{town} / {look}", 20)
            if j % 2 == 0:
                _label(tile, f'goal: "{cmd}"', TILE[1] - 10, 0.42)
            tiles.append(tile)
        rows.append(np.hstack(tiles))
    import sumo

    game = Path(sumo.SUMO_HOME) / "tools" / "game"
    tiles = []
    for name, rel, look, cmd in REAL_NETS:
        pv = preview(TownAssets.load(None, str(game / rel)), cmd, "light", look, seed=seed, approach_m=24.0)
        img = pv.frame.image.copy()
        m = pv.goal_mask > 0
        img[m] = (0.45 * img[m] + np.array([0, 140, 0])).astype(np.uint8)
        tile = cv2.resize(img, TILE, interpolation=cv2.INTER_AREA)
        _label(tile, f"{name} / {look} (SUMO wheel)", 20)
        _label(tile, f'goal: "{cmd}"', TILE[1] - 10, 0.42)
        tiles.append(tile)
    rows.append(np.hstack(tiles))
    sheet = np.vstack(rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), sheet, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return sheet
