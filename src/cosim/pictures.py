"""An episode's pictures and files: result.json, config.json, the camera strip and the top-down view."""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

from cosim.annotate import Goal
from cosim.render import Renderer
from cosim.trace import EpisodeTrace
from cosim.world import STEP_S
from sumo_scenarios.netmap import NetMap


def write_artefacts(out: Path, cfg, result: dict, trace: EpisodeTrace, goal: Goal | None,
                    netmap: NetMap | None, renderer: Renderer | None = None, pictures: bool = True) -> None:
    """config.json (`cfg`, an EpisodeConfig) and result.json; with `pictures` the strip and the top-down."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    (out / "result.json").write_text(json.dumps(result, indent=2, sort_keys=True))
    if pictures and trace.frames and renderer is not None and goal is not None:
        cv2.imwrite(str(out / "camera_strip.png"), camera_strip(trace, cfg.strip_frames, renderer, goal))
    if pictures and netmap is not None and trace.xy:
        cv2.imwrite(str(out / "topdown.png"), topdown(netmap, trace, goal))


def shade_goal(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A copy of `img` with the goal region `mask` shaded green (the strip's and the video's look)."""
    over = img.copy()
    over[mask > 0] = (0.5 * over[mask > 0] + np.array([0, 110, 0])).astype(np.uint8)
    return over


def camera_strip(trace: EpisodeTrace, n: int, renderer: Renderer, goal: Goal, width: int = 320) -> np.ndarray:
    """`n` frames spread over the episode, the true goal region shaded green; where the agent sent its
    prediction, the predicted goal region shaded blue and the goal it drove to as a red dot."""
    idx = np.unique(np.linspace(0, len(trace.frames) - 1, min(n, len(trace.frames))).round().astype(int))
    tiles = []
    for i in idx:
        f = trace.frames[i]
        step, img, pose = f.step, f.draw(renderer), f.pose
        over = shade_goal(img, renderer.goal_mask(pose, goal.region))
        if step in trace.predicted:
            png, gx, gy = trace.predicted[step]
            pm = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
            if pm is not None:
                pm = cv2.resize(pm, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
                over[pm > 0] = (0.55 * over[pm > 0] + np.array([110, 40, 0])).astype(np.uint8)
            uv, ok = renderer.cam.project(np.array([[gx, gy, 0.0]]))
            if ok[0]:
                cv2.circle(over, (int(uv[0, 0]), int(uv[0, 1])), 7, (0, 0, 230), -1)
        h = int(round(img.shape[0] * width / img.shape[1]))
        tile = cv2.resize(over, (width, h), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"t={step * STEP_S:.1f}s", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        tiles.append(tile)
    return np.hstack(tiles)


def topdown(netmap: NetMap, trace: EpisodeTrace, goal: Goal | None, margin_m: float = 40.0) -> np.ndarray:
    """The net around the driven path: the goal, every twelfth plan, and the traffic at the end."""
    from cosim.video import GOAL_BGR, PARKED_BGR, VEHICLE_BGR, draw_legend, draw_traffic
    from sumo_scenarios.topdown import Canvas, draw_net

    xy = np.asarray(trace.xy)
    pts = [xy] + ([goal.region] if goal is not None else [])
    allp = np.vstack(pts)
    canvas = Canvas.fit(allp.min(0), allp.max(0), max_px=900, margin_m=margin_m)
    draw_net(netmap, canvas, labels=True)
    if goal is not None:
        canvas.fill(goal.region, GOAL_BGR)
        canvas.dot(goal.point, (0, 0, 200), 5)
    for plan in trace.plans[:: max(len(trace.plans) // 12, 1)]:
        canvas.line(plan, (200, 160, 60), 1)
    canvas.line(xy, (200, 40, 20), 2)
    canvas.dot(xy[0], (0, 160, 0), 5)
    draw_traffic(canvas, trace.vehicles)
    draw_legend(canvas.image, [("driven path", (200, 40, 20)), ("start", (0, 160, 0)), ("goal", GOAL_BGR),
                               ("plans", (200, 160, 60)), ("car (at the end)", VEHICLE_BGR["car"]),
                               ("person", VEHICLE_BGR["pedestrian"]), ("parked", PARKED_BGR)])
    return canvas.image
