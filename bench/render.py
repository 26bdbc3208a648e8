"""Renderer throughput: frames/s at 640x480 and 1600x1200 on a town scene with traffic, one thread.

The scene is a real one: grid town, medium traffic after a 30 s warm-up; the ego pose moves
along its lane from frame to frame so culling and clipping vary as they do in an episode.
In the same run, a city net from the eclipse-sumo wheel (the OSM-derived DRT net, 8109 edges)
at 640x480, day and night, with its ratio to the grid town (target: within 2x).

And the richer frame (buildings, trees, lamp posts, kerbs, people, cyclists, brake lights, a wet
road) against the renderer before it (`--against`, default 4c14950, checked out in a git
worktree): downtown, medium traffic, 640x480, day and rain, each revision in a fresh process of
its own drawing its own world from the same seed (the older one has no cyclists). Targets: the
richer frame at >= 300 fps day and >= 150 fps rain.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import ROOT, emit, single_thread, timed, worktree  # noqa: E402

from lego_protocol.camera import CameraModel  # noqa: E402
from cosim.episode import TownAssets  # noqa: E402
from cosim.preview import preview  # noqa: E402
from cosim.render import Renderer  # noqa: E402


REFERENCE = "4c14950"  # the last revision before the streetscape
# what each revision runs: only APIs both have (TownAssets.load, preview, Renderer)
FRAME_FPS = """
import json, math, statistics, time
import cv2
cv2.setNumThreads(1)
from cosim.episode import TownAssets
from cosim.preview import preview
from cosim.render import Renderer
from lego_protocol.camera import CameraModel
assets = TownAssets.load("downtown")
out = {}
for look in ("day", "rain"):
    pv = preview(assets, "Keep the lane", "medium", look, seed=2, warmup_s=30.0)
    x, y, yaw = pv.pose
    poses = [(x + d * math.cos(yaw), y + d * math.sin(yaw), yaw) for d in range(40)]
    r = Renderer(assets.scene, CameraModel.front(640, 480), look, seed=0, cache=assets.render_cache)
    r.render(poses[0], pv.vehicles, {})
    ts = []
    for k in range(400):
        t0 = time.perf_counter()
        r.render(poses[k % 40], pv.vehicles, {}, frame_index=k, with_labels=False)
        ts.append(time.perf_counter() - t0)
    out[look] = round(1.0 / statistics.median(ts), 1)
    out["road_users_" + look] = len(pv.vehicles)
print(json.dumps(out))
"""


def frame_fps(src: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", FRAME_FPS], env=env, check=True, capture_output=True, text=True,
                         timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def richer_frame(against: str, trees: Path) -> dict:
    ref = frame_fps(worktree(against, trees) / "src")
    now = frame_fps(ROOT / "src")
    return {"town": "downtown", "traffic": "medium", "reference": against,
            "fps_640x480_day": now["day"], "fps_640x480_rain": now["rain"],
            "reference_fps_640x480_day": ref["day"], "reference_fps_640x480_rain": ref["rain"],
            "ratio_day": round(now["day"] / ref["day"], 3), "ratio_rain": round(now["rain"] / ref["rain"], 3),
            "road_users": now["road_users_day"], "reference_road_users": ref["road_users_day"],
            "meets_targets": now["day"] >= 300 and now["rain"] >= 150}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default=REFERENCE, help="the revision the richer frame is compared with")
    ap.add_argument("--trees", type=Path, default=ROOT / "runs" / "bench-trees", help="where its worktree is kept")
    ap.add_argument("--only-richer", action="store_true", help="only the richer frame against the reference")
    a = ap.parse_args(argv)
    if a.only_richer:
        emit("render", richer_frame=richer_frame(a.against, a.trees))
        return
    single_thread()
    assets = TownAssets.load("grid")
    pv = preview(assets, "Stop at the bus stop", "medium", "day", seed=3, warmup_s=30.0)
    x, y, yaw = pv.pose
    import math

    poses = [(x + d * math.cos(yaw), y + d * math.sin(yaw), yaw) for d in range(0, 40)]
    out = {"town": "grid", "traffic": "medium", "vehicles_in_scene": len(pv.vehicles)}
    for w, h in ((640, 480), (1600, 1200)):
        for look in ("day", "night", "fog", "rain"):
            r = Renderer(assets.scene, CameraModel.front(w, h), look, seed=0)
            i = iter(range(10**9))
            for labels in (False, True):
                n = 300 if w == 640 else 60
                ts = timed(lambda: r.render(poses[next(i) % len(poses)], pv.vehicles, {}, with_labels=labels), n)
                key = f"fps_{w}x{h}_{look}" + ("_with_labels" if labels else "")
                out[key] = round(1.0 / statistics.median(ts), 1)
    out["target_fps_640x480"] = 300
    out["meets_target"] = out["fps_640x480_day"] >= 300
    import sumo

    drt = Path(sumo.SUMO_HOME) / "tools" / "game" / "DRT" / "osm.net.xml"
    city = TownAssets.load(None, str(drt))
    cv = preview(city, "Keep the lane", "medium", "day", seed=3, warmup_s=30.0)
    cx, cy, cyaw = cv.pose
    cposes = [(cx + d * math.cos(cyaw), cy + d * math.sin(cyaw), cyaw) for d in range(0, 40)]
    out["city_net"] = {"net": "DRT/osm.net.xml", "edges": len(city.netmap.edges_lanes),
                       "vehicles_in_scene": len(cv.vehicles)}
    for look in ("day", "night"):
        r = Renderer(city.scene, CameraModel.front(640, 480), look, seed=0)
        i = iter(range(10**9))
        ts = timed(lambda: r.render(cposes[next(i) % len(cposes)], cv.vehicles, {}), 300)
        fps = round(1.0 / statistics.median(ts), 1)
        out["city_net"][f"fps_640x480_{look}"] = fps
        out["city_net"][f"ratio_to_grid_{look}"] = round(fps / out[f"fps_640x480_{look}"], 3)
    out["city_net"]["within_2x"] = min(out["city_net"]["ratio_to_grid_day"], out["city_net"]["ratio_to_grid_night"]) >= 0.5
    out["richer_frame"] = richer_frame(a.against, a.trees)
    emit("render", **out)


if __name__ == "__main__":
    main()
