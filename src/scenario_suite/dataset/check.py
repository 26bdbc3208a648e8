"""`lego-drive dataset check`: statistics per split and type, and a validation of every record.

A record is bad when a field is missing or mistyped, its frame cannot be read or has the
wrong size, a command's mask is empty or lies outside the frame, its stored PNG disagrees
with the polygon, the goal pixel is outside the mask, or the goal point is neither on a
drivable surface nor in a bay. The town maps are read from their XML (no simulation).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from lego_drive.data.projection import camera_from_dict, goal_mask
from lego_drive.data.records import SPLITS, read_index, read_manifest, schema_errors
from scenario_suite.dataset.make import content_hash, split_counts
from lego_protocol import geometry as geo

MASK_PNG_TOLERANCE = 0.02  # share of the mask's pixels a re-drawn mask may differ by (JPEG-free PNG: 0)


@dataclass
class CheckReport:
    stats: dict = field(default_factory=dict)
    bad: list[tuple[str, str]] = field(default_factory=list)  # (record id, reason)
    hash_ok: bool = True

    @property
    def ok(self) -> bool:
        return not self.bad and self.hash_ok


@lru_cache(maxsize=8)
def _drivable(town: str, net: str = "", additional: tuple[str, ...] = ()):
    from cosim.episode import TownAssets
    from cosim.scene import DrivableArea

    return DrivableArea(TownAssets.load(None if net else town, net or None, additional).scene)


def check_record(split_dir: Path, rec: dict, net: str = "", additional: tuple[str, ...] = ()) -> list[str]:
    """Reasons a record is bad (empty when it is good)."""
    errs = schema_errors(rec)
    if errs:
        return errs
    cam = camera_from_dict(rec["camera"])
    img = cv2.imread(str(split_dir / rec["image"]), cv2.IMREAD_COLOR)
    if img is None:
        return [f"frame {rec['image']} cannot be read"]
    if img.shape[:2] != (cam.height_px, cam.width_px):
        errs.append(f"frame is {img.shape[1]}x{img.shape[0]}, camera says {cam.width_px}x{cam.height_px}")
    pose = (rec["ego_world"]["x_m"], rec["ego_world"]["y_m"], rec["ego_world"]["yaw_rad"])
    try:
        drivable = _drivable(rec["town"], net, tuple(additional))
    except Exception as e:  # a town that no longer exists is a bad record, not a crash
        return errs + [f"town {rec['town']!r} cannot be loaded: {e}"]
    for i, c in enumerate(rec["commands"]):
        g = c["goal"]
        mask = goal_mask(cam, g["region_ego"])
        area = int(np.count_nonzero(mask))
        if area == 0:
            errs.append(f"command {i}: the goal region is not in the frame (empty mask)")
            continue
        stored = cv2.imread(str(split_dir / c["mask"]), cv2.IMREAD_GRAYSCALE)
        if stored is None:
            errs.append(f"command {i}: mask {c['mask']} cannot be read")
        elif stored.shape != mask.shape:
            errs.append(f"command {i}: mask PNG is {stored.shape[::-1]}, frame is {mask.shape[::-1]}")
        elif np.count_nonzero((stored > 0) != (mask > 0)) > MASK_PNG_TOLERANCE * area:
            errs.append(f"command {i}: mask PNG disagrees with the goal polygon")
        if c["mask_area_px"] != area:
            errs.append(f"command {i}: mask_area_px {c['mask_area_px']} but the polygon covers {area} px")
        if len(g["pixel"]) != 2 or not all(np.isfinite(g["pixel"])):
            errs.append(f"command {i}: goal pixel {g['pixel']} is not a pixel")
        else:
            u, v = (int(round(x)) for x in g["pixel"])
            if not (0 <= u < cam.width_px and 0 <= v < cam.height_px):
                errs.append(f"command {i}: goal pixel ({u}, {v}) is outside the frame")
            elif not mask[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2].any():
                errs.append(f"command {i}: goal pixel ({u}, {v}) is outside the goal mask")
        world = geo.local_to_world([g["point_ego"]], pose)[0]
        if not drivable.contains(world):
            errs.append(f"command {i}: goal point ({world[0]:.1f}, {world[1]:.1f}) is off the drivable area")
        if not c["steps"] or not c["text"].strip():
            errs.append(f"command {i}: no steps or no text")
    return errs


def check_dataset(root: str | Path, progress: bool = False) -> CheckReport:
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"no dataset folder {root}")
    manifest = read_manifest(root)
    req = manifest.get("request", {})
    net, additional = req.get("net", ""), tuple(req.get("additional", ()))  # a dataset made on a user's net
    rep = CheckReport()
    for split in SPLITS:
        recs = read_index(root / split)
        rep.stats[split] = split_counts(recs)
        seen = set()
        it = recs
        if progress:
            from tqdm import tqdm

            it = tqdm(recs, desc=f"check {split}", unit="frame")
        for rec in it:
            rid = rec.get("id", "?") if isinstance(rec, dict) else "?"
            if rid in seen:
                rep.bad.append((rid, "duplicate id"))
            seen.add(rid)
            if isinstance(rec, dict) and rec.get("split") != split:
                rep.bad.append((rid, f"split field {rec.get('split')!r} in the {split} index"))
            for reason in (check_record(root / split, rec, net, additional) if isinstance(rec, dict) else ["not an object"]):
                rep.bad.append((rid, reason))
        want = manifest.get("request", {}).get(split)
        if want is not None and want != len(recs):
            rep.bad.append((split, f"{len(recs)} frames, the manifest asked for {want}"))
    rep.hash_ok = content_hash(root) == manifest.get("content_hash")
    return rep
