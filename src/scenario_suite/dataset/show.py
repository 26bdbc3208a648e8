"""`lego-drive dataset show`: a grid of samples with the goal mask, the goal pixel and the command."""
from __future__ import annotations

import textwrap
from pathlib import Path

import cv2
import numpy as np

from lego_drive.data.projection import camera_from_dict, goal_mask
from lego_drive.data.records import read_index

TYPE_COLOURS = {"I": (60, 200, 60), "II": (230, 160, 40), "III": (60, 120, 250)}  # BGR


def sample_tile(split_dir: Path, rec: dict, ci: int, width: int = 320) -> np.ndarray:
    c = rec["commands"][ci]
    img = cv2.imread(str(split_dir / rec["image"]), cv2.IMREAD_COLOR)
    mask = goal_mask(camera_from_dict(rec["camera"]), c["goal"]["region_ego"]) > 0
    col = np.array(TYPE_COLOURS.get(c["type"], (255, 255, 255)))
    img[mask] = (0.45 * img[mask] + 0.55 * col).astype(np.uint8)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(img, contours, -1, tuple(int(x) for x in col), 1, cv2.LINE_AA)
    u, v = c["goal"]["pixel"]
    cv2.circle(img, (int(round(u)), int(round(v))), 5, (0, 0, 255), -1, cv2.LINE_AA)
    cv2.circle(img, (int(round(u)), int(round(v))), 5, (255, 255, 255), 1, cv2.LINE_AA)
    h = int(round(img.shape[0] * width / img.shape[1]))
    # crop to the lower three fifths, where the road is: the sky says little
    tile = cv2.resize(img, (width, h), interpolation=cv2.INTER_AREA)[int(h * 0.3):]
    lines = textwrap.wrap(f"[{c['type']}] {c['text']}", 46)[:4]
    meta = f"{rec['town']} | {rec['traffic']} | {rec['look']} | {c['goal']['distance_m']:.0f} m"
    strip = np.full((16 * (len(lines) + 1) + 6, width, 3), 25, np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(strip, line, (5, 15 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    cv2.putText(strip, meta, (5, 15 + 16 * len(lines)), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (170, 170, 170), 1,
                cv2.LINE_AA)
    return np.vstack([tile, strip])


def show_dataset(root: str | Path, out: str | Path, split: str = "val", n: int = 12, cols: int = 4,
                 seed: int = 0) -> Path:
    """Draw `n` samples spread over the paper types; write a PNG to `out`."""
    root = Path(root)
    recs = read_index(root / split)
    if not recs:
        raise ValueError(f"the {split} split of {root} is empty")
    rng = np.random.default_rng(seed)
    pairs = [(i, j) for i, r in enumerate(recs) for j in range(len(r["commands"]))]
    by_type: dict[str, list] = {}
    for i, j in pairs:
        by_type.setdefault(recs[i]["commands"][j]["type"], []).append((i, j))
    picks: list = []
    while len(picks) < min(n, len(pairs)):
        for t in sorted(by_type):
            left = [p for p in by_type[t] if p not in picks and p[0] not in {q[0] for q in picks}] or \
                   [p for p in by_type[t] if p not in picks]
            if left and len(picks) < n:
                picks.append(left[int(rng.integers(len(left)))])
    tiles = [sample_tile(root / split, recs[i], j) for i, j in picks]
    hmax = max(t.shape[0] for t in tiles)
    tiles = [np.vstack([t, np.full((hmax - t.shape[0], t.shape[1], 3), 25, np.uint8)]) for t in tiles]
    while len(tiles) % cols:
        tiles.append(np.full_like(tiles[0], 25))
    rows = [np.hstack(tiles[r:r + cols]) for r in range(0, len(tiles), cols)]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.vstack(rows))
    return out
