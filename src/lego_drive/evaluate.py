"""`lego-drive eval`: the paper's three tables on a dataset split, as `report.md` and `metrics.json`.

Per (frame, command) sample and model: the goal network's goal, the planner's trajectory and
its end (the body centre). `metrics.json` is `{model: {type: {...}}}` with types I, II, III,
all (and `wording` seen / val_only), each with at least:
- `min_fde_m`: trajectory end to the model's own goal (the paper's reading of minFDE);
- `min_fde_gt_m`: trajectory end to the true goal point;
- `smoothness`: mean curvature (1/m) along the trajectory where it moves (> 0.5 m/s), the
  official code's radius-of-curvature metric; `mean_sq_jerk`: mean squared jerk (m²/s⁶);
- `sr_3m`, `sr_2m`: share of trajectory ends within 3 m (2 m) of the true goal region;
- `mask_iou`: IoU of the predicted mask (threshold 0.4) with the true one at the working
  resolution; `goal_px_err`: goal pixel error, in pixels of the stored 640-wide frame;
- goal improvement: `goal_obstacle_m` (goal to the nearest obstacle's centre, higher is
  better), `goal_centroid_m` (to the true region's centroid), `goal_lane_centre_m` (to the
  nearest lane centre line); `n`.

And `places`, per model: of the commands whose goal is a place (a stop or slow-down at a point of
interest, a bus stop, a parking area), the share the model finds in the frame (`present_seen`),
and of the absent commands (`lego_drive.data.absent`: a place the frame does not show) the share
it finds anyway (`absent_seen`, false finds), over all and per kind (`by_kind`). Found is what the
learned agent drives on: its confidence (the presence head's probability, or else the mask's peak)
at `SEEN_CONFIDENCE` or more.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from lego_drive.data.dataset import LANE_S_M
from lego_drive.data.projection import camera_from_dict, goal_mask, scaled_camera
from lego_drive.model import SEEN_CONFIDENCE, LeGoDrive, goal_confidence, to_cartesian
from lego_protocol import geometry as geo

TYPES = ("I", "II", "III")
PLACE_KINDS = ("stop_at", "slow_at", "stop_bus_stop", "park_area")
KEYS = ("min_fde_m", "min_fde_gt_m", "smoothness", "mean_sq_jerk", "sr_3m", "sr_2m", "mask_iou", "goal_px_err",
        "goal_obstacle_m", "goal_centroid_m", "goal_lane_centre_m")


def point_polygon_distance(poly: np.ndarray, p: np.ndarray) -> float:
    """0 inside the polygon, else the distance to its boundary (m)."""
    poly = np.asarray(poly, float)
    if geo.points_in_polygon(poly, [p])[0]:
        return 0.0
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - p).T)))


def trajectory_metrics(xy: np.ndarray, dt: float) -> tuple[float, float]:
    """(mean curvature where moving, mean squared jerk) of an (N, 2) trajectory sampled every dt."""
    v = (xy[2:] - xy[:-2]) / (2 * dt)  # central differences: no one-sided end effects
    a = (xy[2:] - 2 * xy[1:-1] + xy[:-2]) / dt ** 2
    j = np.diff(xy, 3, axis=0) / dt ** 3
    speed = np.hypot(v[:, 0], v[:, 1])
    moving = speed > 0.5
    kappa = np.abs(v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.maximum(speed, 1e-6) ** 3
    smooth = float(kappa[moving].mean()) if moving.any() else 0.0
    return smooth, float((j ** 2).sum(1).mean())


def sample_metrics(rec: dict, cmd: dict, goal_ego, end_ego, traj_xy, dt: float, pred_mask, gt_mask, goal_px,
                   gt_px, px_scale: float, lanes: np.ndarray, lanes_valid) -> dict:
    region = np.asarray(cmd["goal"]["region_ego"], float)
    gt_point = np.asarray(cmd["goal"]["point_ego"], float)
    d_region = point_polygon_distance(region, end_ego)
    smooth, jerk = trajectory_metrics(traj_xy, dt)
    inter = np.logical_and(pred_mask, gt_mask).sum()
    union = np.logical_or(pred_mask, gt_mask).sum()
    obst = [np.hypot(o["x_m"] - goal_ego[0], o["y_m"] - goal_ego[1]) for o in rec["obstacles"]]
    lane_d = [abs(float(geo.project(lanes[i], [goal_ego])[1][0])) for i in range(3) if lanes_valid[i]]
    return {"min_fde_m": float(np.hypot(*(end_ego - goal_ego))), "min_fde_gt_m": float(np.hypot(*(end_ego - gt_point))),
            "smoothness": smooth, "mean_sq_jerk": jerk, "sr_3m": float(d_region <= 3.0), "sr_2m": float(d_region <= 2.0),
            "mask_iou": float(inter / union) if union else 0.0,
            "goal_px_err": float(np.hypot(*(np.asarray(goal_px) - np.asarray(gt_px))) * px_scale),
            "goal_obstacle_m": float(min(obst)) if obst else math.nan,
            "goal_centroid_m": float(np.hypot(*(goal_ego - geo.polygon_centroid(region)))),
            "goal_lane_centre_m": min(lane_d) if lane_d else math.nan}


def aggregate(rows: list[dict]) -> dict:
    out = {}
    groups = {t: [r for r in rows if r["type"] == t] for t in TYPES}
    groups["all"] = rows
    for g, rs in groups.items():
        out[g] = {"n": len(rs)}
        for k in KEYS:
            vals = [r[k] for r in rs if not math.isnan(r[k])]
            out[g][k] = round(float(np.mean(vals)), 4) if vals else None
    out["wording"] = {}
    for name, flag in (("seen", False), ("val_only", True)):
        rs = [r for r in rows if r["val_only"] == flag]
        out["wording"][name] = {"n": len(rs), **{k: round(float(np.mean([r[k] for r in rs])), 4) if rs else None
                                                  for k in ("sr_3m", "sr_2m", "mask_iou", "goal_px_err", "min_fde_gt_m")}}
    return out


@torch.no_grad()
def evaluate_model(model: LeGoDrive, split, batch: int = 32, keep: int = 0) -> tuple[list[dict], list[dict]]:
    """Per-sample metric rows over a `SplitTensors`; also the first `keep` samples' outputs for pictures."""
    model.eval()
    cfg = model.goal_net.cfg
    S = torch.as_tensor(LANE_S_M, dtype=torch.float32)
    rows, kept = [], []
    oc = (model.plain if model.planner is None else model.planner.opt).cfg
    dt = oc.horizon_s / (oc.n_samples - 1)
    for i in range(0, len(split), batch):
        idx = list(range(i, min(i + batch, len(split))))
        b, e = split.batch(idx)
        out = model(b, e)
        poly = b["lanes"][:, 0]
        traj = to_cartesian(poly, out.trajectory_sd[..., 0], out.trajectory_sd[..., 1], S).numpy()
        end = to_cartesian(poly, out.end_sd[:, :1], out.end_sd[:, 1:], S)[:, 0].numpy()
        prob = F.interpolate(out.mask_logits, size=(cfg.height_px, cfg.width_px), mode="bilinear",
                             align_corners=False).sigmoid()[:, 0].numpy() > cfg.mask_threshold
        conf = goal_confidence(out.mask_logits, out.presence_logit).numpy()
        for j, k in enumerate(idx):
            fi, ci = split.items[k]
            rec = split.records[fi]
            cmd = rec["commands"][ci]
            cam = scaled_camera(camera_from_dict(rec["camera"]), cfg.width_px, cfg.height_px)
            gt = goal_mask(cam, cmd["goal"]["region_ego"]) > 0
            r = sample_metrics(rec, cmd, out.goal_ego[j].numpy(), end[j], traj[j], dt, prob[j], gt,
                               out.goal_px[j].numpy(), b["goal_px"][j].numpy(), rec["camera"]["width_px"] / cfg.width_px,
                               b["lanes"][j].numpy(), b["lanes_valid"][j].numpy())
            r.update(type=cmd["type"], val_only=bool(cmd["val_only_wording"]), id=split.ids[k],
                     kind=cmd["steps"][0]["kind"], confidence=round(float(conf[j]), 4))
            rows.append(r)
            if len(kept) < keep:
                kept.append({"k": k, "mask": prob[j], "goal_px": out.goal_px[j].numpy(), "goal_ego": out.goal_ego[j].numpy(),
                             "traj": traj[j], "end": end[j]})
    return rows, kept


def place_shares(present: list[tuple[str, float]], absent: list[tuple[str, float]],
                 threshold: float = SEEN_CONFIDENCE) -> dict:
    """Of (kind, confidence) pairs for places in view and not, the share found (confidence at
    `threshold` or more), over all and per kind: a head that finds absent places rarely can still
    miss most cafes in view, when most absent commands it learnt from named a cafe."""

    def share(v):
        return round(float(np.mean(np.asarray(v) >= threshold)), 4) if v else None

    def shares(pres, abse):
        return {"present_n": len(pres), "present_seen": share(pres), "absent_n": len(abse), "absent_seen": share(abse)}

    out = shares([c for _, c in present], [c for _, c in absent])
    kinds = sorted({k for k, _ in present} | {k for k, _ in absent})
    out["by_kind"] = {k: shares([c for kk, c in present if kk == k], [c for kk, c in absent if kk == k])
                      for k in kinds}
    return out


def place_detection(model: LeGoDrive, split, rows: list[dict], batch: int = 32) -> dict:
    """How often the model finds a place in view (`rows`, evaluate_model's) and one not in view (the
    split's absent commands): its confidence at `SEEN_CONFIDENCE` or more, over all and per kind."""
    from lego_drive.train import absent_confidence

    present = [(r["kind"], r["confidence"]) for r in rows if r["kind"] in PLACE_KINDS]
    absent = list(zip([step[0] for step in split.absent_steps], absent_confidence(model, split, batch).tolist()))
    return place_shares(present, absent)


def _f(x, nd: int = 3) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def report_markdown(metrics: dict, data_hash: str, split: str) -> str:
    models = list(metrics)
    lines = [f"# LeGo-Drive evaluation ({split} split, dataset {data_hash[:12]})", ""]
    if "decoupled" in metrics and "e2e" in metrics:
        lines += ["## Goal improvement (Initial = Decoupled, Improved = E2E)", "",
                  "| type | obstacle dist. (m) ↑ initial | improved | mask-centroid dist. (m) ↓ initial | improved | "
                  "lane-centre dist. (m) ↓ initial | improved |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for t in TYPES + ("all",):
            d, e = metrics["decoupled"][t], metrics["e2e"][t]
            lines.append(f"| {t} | {_f(d['goal_obstacle_m'])} | {_f(e['goal_obstacle_m'])} | {_f(d['goal_centroid_m'])} | "
                         f"{_f(e['goal_centroid_m'])} | {_f(d['goal_lane_centre_m'])} | {_f(e['goal_lane_centre_m'])} |")
        lines.append("")
    lines += ["## Trajectory evaluation per type", "",
              "| model | type | n | minFDE (m) ↓ to own goal | to true goal | smoothness (1/m) ↓ | mean sq. jerk ↓ | "
              "SR 3 m (%) ↑ | SR 2 m (%) ↑ |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m in models:
        for t in TYPES:
            r = metrics[m][t]
            lines.append(f"| {m} | {t} | {r['n']} | {_f(r['min_fde_m'], 4)} | {_f(r['min_fde_gt_m'])} | "
                         f"{_f(r['smoothness'], 4)} | {_f(r['mean_sq_jerk'])} | {_pct(r['sr_3m'])} | {_pct(r['sr_2m'])} |")
    lines += ["", "## Model comparison (all of the split)", "",
              "| model | minFDE (m) ↓ | to true goal | smoothness ↓ | SR 3 m (%) ↑ | SR 2 m (%) ↑ | mask IoU ↑ | "
              "goal px err ↓ |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m in models:
        r = metrics[m]["all"]
        lines.append(f"| {m} | {_f(r['min_fde_m'], 4)} | {_f(r['min_fde_gt_m'])} | {_f(r['smoothness'], 4)} | "
                     f"{_pct(r['sr_3m'])} | {_pct(r['sr_2m'])} | {_f(r['mask_iou'])} | {_f(r['goal_px_err'], 1)} |")
    lines += ["", "## Wordings seen in training against val-only wordings", "",
              "| model | wording | n | SR 3 m (%) | mask IoU | goal px err | dist. to true goal (m) |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for m in models:
        for w in ("seen", "val_only"):
            r = metrics[m]["wording"][w]
            lines.append(f"| {m} | {w} | {r['n']} | {_pct(r['sr_3m'])} | {_f(r['mask_iou'])} | {_f(r['goal_px_err'], 1)} | "
                         f"{_f(r['min_fde_gt_m'])} |")
    if all("places" in metrics[m] for m in models):
        lines += ["", f"## Places in view and not (found: the learned agent's confidence ≥ {SEEN_CONFIDENCE})", "",
                  "| model | place in view: found (%) ↑ | n | place not in view: found anyway (%) ↓ | n |",
                  "| --- | --- | --- | --- | --- |"]
        for m in models:
            r = metrics[m]["places"]
            lines.append(f"| {m} | {_pct(r['present_seen'])} | {r['present_n']} | {_pct(r['absent_seen'])} | "
                         f"{r['absent_n']} |")
            for k, rk in r.get("by_kind", {}).items():
                lines.append(f"| {m} · {k} | {_pct(rk['present_seen'])} | {rk['present_n']} | "
                             f"{_pct(rk['absent_seen'])} | {rk['absent_n']} |")
    lines += ["", "![qualitative](qualitative.png)", ""]
    return "\n".join(lines)


MODEL_COLOURS = {"cascade": (60, 60, 230), "decoupled": (40, 170, 240), "e2e": (60, 200, 60)}  # BGR


def qualitative(split, kept: dict[str, list[dict]], n: int = 6, tile_w: int = 320) -> np.ndarray:
    """Rows of samples: the frame with the true region (white), each model's mask and goal; a top-down view."""
    names = list(kept)
    rows = []
    for j in range(min(n, min(len(v) for v in kept.values()))):
        k = kept[names[0]][j]["k"]
        fi, ci = split.items[k]
        rec = split.records[fi]
        cmd = rec["commands"][ci]
        img = (split.images[split.frame_of[k]].permute(1, 2, 0).numpy()[:, :, ::-1]).copy()
        h, w = img.shape[:2]
        img = cv2.resize(img, (tile_w, int(round(h * tile_w / w))), interpolation=cv2.INTER_LINEAR)
        sc = tile_w / w
        cam = scaled_camera(camera_from_dict(rec["camera"]), img.shape[1], img.shape[0])
        gtm = goal_mask(cam, cmd["goal"]["region_ego"])
        cs, _ = cv2.findContours(gtm, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, cs, -1, (255, 255, 255), 1, cv2.LINE_AA)
        top = np.full((img.shape[0], img.shape[0], 3), 235, np.uint8)
        ppm = top.shape[0] / 70.0  # 70 m ahead fills the height

        def to_top(p):
            return int(round(top.shape[1] / 2 - p[1] * ppm)), int(round(top.shape[0] - 6 - p[0] * ppm))

        for ln in split.t["lanes"][k][split.t["lanes_valid"][k]].numpy():
            cv2.polylines(top, [np.array([to_top(p) for p in ln], np.int32)], False, (160, 160, 160), 1, cv2.LINE_AA)
        cv2.polylines(top, [np.array([to_top(p) for p in cmd["goal"]["region_ego"]], np.int32)], True, (0, 0, 0), 1)
        for ob in rec["obstacles"]:
            cv2.circle(top, to_top((ob["x_m"], ob["y_m"])), 3, (200, 120, 40), -1)
        for name in names:
            o = kept[name][j]
            col = MODEL_COLOURS.get(name, (200, 0, 200))
            m = cv2.resize(o["mask"].astype(np.uint8) * 255, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
            cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, cs, -1, col, 1, cv2.LINE_AA)
            u, v = o["goal_px"] * sc
            cv2.circle(img, (int(round(u)), int(round(v))), 4, col, -1, cv2.LINE_AA)
            cv2.polylines(top, [np.array([to_top(p) for p in o["traj"]], np.int32)], False, col, 1, cv2.LINE_AA)
            cv2.drawMarker(top, to_top(o["goal_ego"]), col, cv2.MARKER_TILTED_CROSS, 8, 1)
        gu, gv = np.asarray(cmd["goal"]["pixel"]) * tile_w / rec["camera"]["width_px"]
        cv2.drawMarker(img, (int(round(gu)), int(round(gv))), (255, 255, 255), cv2.MARKER_CROSS, 9, 1)
        strip = np.full((22, img.shape[1] + top.shape[1], 3), 25, np.uint8)
        cv2.putText(strip, f"[{cmd['type']}] {cmd['text']}"[:70], (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.vstack([np.hstack([img, top]), strip]))
    legend = np.full((22, rows[0].shape[1], 3), 25, np.uint8)
    x = 4
    for name in names + ["true"]:
        col = MODEL_COLOURS.get(name, (255, 255, 255))
        cv2.putText(legend, name, (x, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, col, 1, cv2.LINE_AA)
        x += 90
    return np.vstack([legend] + rows)


def resolve_models(spec: str, runs_dir: str | Path) -> dict[str, Path]:
    """Model name -> checkpoint for a comma-separated list of names and paths: a path ending in .pt
    is named by its folder (runs/train/x/e2e/checkpoint.pt -> e2e); a name is its folder under
    `runs_dir`, or else the model of that name shipped with the package."""
    from lego_drive.train import shipped_checkpoint

    models = {}
    for item in (x.strip() for x in spec.split(",") if x.strip()):
        if item.endswith(".pt"):
            path = Path(item)
            models[path.parent.name if path.stem == "checkpoint" else path.stem] = path
            continue
        path = Path(runs_dir) / item / "checkpoint.pt"
        shipped = shipped_checkpoint(item)
        models[item] = shipped if not path.is_file() and shipped.is_file() else path
    return models


def evaluate(data: str | Path, models: dict[str, str | Path], out: str | Path, split: str = "val",
             limit: int | None = None, text_encoder=None, n_pictures: int = 6) -> dict:
    """Evaluate checkpoints by name; write report.md, metrics.json, qualitative.png into `out`."""
    from lego_drive.data.records import read_manifest
    from lego_drive.train import SplitTensors, load_checkpoint

    if text_encoder is None:
        from lego_drive.text import MiniLMEncoder

        text_encoder = MiniLMEncoder()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = read_manifest(Path(data))
    metrics, kept, splits = {}, {}, {}
    for name, path in models.items():
        model, ck = load_checkpoint(path)
        cfg = model.goal_net.cfg
        key = (cfg.width_px, cfg.height_px)
        if key not in splits:
            from lego_drive.train import TrainConfig

            splits[key] = SplitTensors(Path(data), split, TrainConfig(width_px=key[0], height_px=key[1]), text_encoder,
                                       limit, absent=True)
        rows, kept[name] = evaluate_model(model, splits[key], keep=n_pictures)
        metrics[name] = aggregate(rows)
        metrics[name]["places"] = place_detection(model, splits[key], rows)
        metrics[name]["train_seconds"] = ck.get("train_seconds")
        metrics[name]["checkpoint"] = str(path)
        (out / f"samples_{name}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    (out / "report.md").write_text(report_markdown(metrics, manifest["content_hash"], split))
    if kept and len(splits) == 1:  # the pictures need every model at one resolution
        cv2.imwrite(str(out / "qualitative.png"), qualitative(next(iter(splits.values())), kept, n_pictures))
    return metrics
