"""The dataset's on-disk format: one JSON line per kept frame, documented in docs/dataset.md.

Everything here is plain data: the generator (scenario_suite.dataset) writes it, `check`
validates it, the torch `Dataset` reads it. A record that lacks a field or has one of the
wrong type is reported by `schema_errors`, never half-read.
"""
from __future__ import annotations

import json
from pathlib import Path

SCHEMA_VERSION = 1
SPLITS = ("train", "val")
PAPER_TYPES = ("I", "II", "III")
MODES = ("stop", "pass", "slow")
INDEX_FILE = "index.jsonl"
MANIFEST_FILE = "manifest.json"
REQUEST_FILE = "request.json"

_NUM = (int, float)
FRAME_FIELDS = {"schema": int, "id": str, "split": str, "drive": int, "frame": int, "town": str, "traffic": str,
                "look": str, "drive_seed": int, "drive_command": str, "sim_time_s": _NUM, "step": int,
                "image": str, "camera": dict, "ego": dict, "ego_world": dict, "lanes": dict, "obstacles": list,
                "landmarks": list, "commands": list}
CAMERA_FIELDS = {"width_px": int, "height_px": int, "K": list, "T_cam_from_ego": list}
EGO_FIELDS = {"speed_mps": _NUM, "accel_mps2": _NUM, "steer_rad": _NUM, "length_m": _NUM, "width_m": _NUM,
              "wheelbase_m": _NUM, "rear_overhang_m": _NUM, "lane_id": str}
EGO_WORLD_FIELDS = {"x_m": _NUM, "y_m": _NUM, "yaw_rad": _NUM}
LANE_FIELDS = {"lane_id": str, "centre": list, "s_m": list, "width_m": _NUM}
OBSTACLE_FIELDS = {"id": str, "cls": str, "x_m": _NUM, "y_m": _NUM, "heading_rad": _NUM, "vx_mps": _NUM,
                   "vy_mps": _NUM, "length_m": _NUM, "width_m": _NUM, "parked": bool}
LANDMARK_FIELDS = {"id": str, "kind": str, "x_m": _NUM, "y_m": _NUM, "footprint": list}
COMMAND_FIELDS = {"text": str, "forms": list, "val_only_wording": bool, "type": str, "steps": list, "goal": dict,
                  "mask": str, "mask_area_px": int}
STEP_FIELDS = {"kind": str, "target": str, "side": str}
GOAL_FIELDS = {"region_ego": list, "point_ego": list, "heading_rad": _NUM, "pixel": list, "target_lane": str,
               "mode": str, "landmark": str, "speed_limit_mps": _NUM, "distance_m": _NUM}


def _check(obj, fields: dict, where: str, errors: list[str]) -> None:
    if not isinstance(obj, dict):
        errors.append(f"{where}: not an object")
        return
    for k, t in fields.items():
        if k not in obj:
            errors.append(f"{where}: missing field {k!r}")
        elif not isinstance(obj[k], t) or (t is not bool and isinstance(obj[k], bool) and bool not in
                                           (t if isinstance(t, tuple) else (t,))):
            errors.append(f"{where}: field {k!r} is {type(obj[k]).__name__}, not {getattr(t, '__name__', 'number')}")


def schema_errors(rec: dict) -> list[str]:
    """Every missing or mistyped field of a frame record (empty when it is well-formed)."""
    errors: list[str] = []
    _check(rec, FRAME_FIELDS, "frame", errors)
    if errors:
        return errors
    if rec["schema"] != SCHEMA_VERSION:
        errors.append(f"frame: schema {rec['schema']}, this code reads {SCHEMA_VERSION}")
    _check(rec["camera"], CAMERA_FIELDS, "camera", errors)
    _check(rec["ego"], EGO_FIELDS, "ego", errors)
    _check(rec["ego_world"], EGO_WORLD_FIELDS, "ego_world", errors)
    lanes = rec["lanes"]
    _check(lanes.get("ego"), LANE_FIELDS, "lanes.ego", errors)
    for side in ("left", "right"):
        if not isinstance(lanes.get(side), list):
            errors.append(f"lanes.{side}: missing or not a list")
            continue
        for i, ln in enumerate(lanes[side]):
            _check(ln, LANE_FIELDS, f"lanes.{side}[{i}]", errors)
    for i, ob in enumerate(rec["obstacles"]):
        _check(ob, OBSTACLE_FIELDS, f"obstacles[{i}]", errors)
    for i, lm in enumerate(rec["landmarks"]):
        _check(lm, LANDMARK_FIELDS, f"landmarks[{i}]", errors)
    if not rec["commands"]:
        errors.append("commands: empty")
    for i, c in enumerate(rec["commands"]):
        _check(c, COMMAND_FIELDS, f"commands[{i}]", errors)
        if not isinstance(c, dict) or any(k not in c for k in ("steps", "goal", "type")):
            continue
        if c["type"] not in PAPER_TYPES:
            errors.append(f"commands[{i}]: type {c['type']!r} is not one of {PAPER_TYPES}")
        if not c["steps"]:
            errors.append(f"commands[{i}]: no steps")
        for j, st in enumerate(c["steps"] if isinstance(c["steps"], list) else []):
            _check(st, STEP_FIELDS, f"commands[{i}].steps[{j}]", errors)
        _check(c["goal"], GOAL_FIELDS, f"commands[{i}].goal", errors)
        if isinstance(c["goal"], dict) and c["goal"].get("mode") not in MODES:
            errors.append(f"commands[{i}].goal: mode {c['goal'].get('mode')!r} is not one of {MODES}")
    return errors


def read_index(split_dir: Path) -> list[dict]:
    """The records of one split, in order; a line that is not JSON raises with its number."""
    path = Path(split_dir) / INDEX_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no {INDEX_FILE} in {split_dir}: not a dataset split (make one with "
                                f"`lego-drive dataset make`)")
    out = []
    with open(path) as fh:
        for n, line in enumerate(fh, 1):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{n}: not JSON ({e})") from None
    return out


def read_manifest(root: Path) -> dict:
    path = Path(root) / MANIFEST_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no {MANIFEST_FILE} in {root}: not a dataset, or its generation has not finished")
    return json.loads(path.read_text())
