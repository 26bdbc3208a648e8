"""Renderer throughput: frames/s at 640x480 and 1600x1200 on a town scene with traffic, one thread.

The scene is a real one: grid town, medium traffic after a 30 s warm-up; the ego pose moves
along its lane from frame to frame so culling and clipping vary as they do in an episode.
In the same run, a city net from the eclipse-sumo wheel (the OSM-derived DRT net, 8109 edges)
at 640x480, day and night, with its ratio to the grid town (target: within 2x).
"""
from __future__ import annotations

import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread, timed  # noqa: E402

from lego_protocol.camera import CameraModel  # noqa: E402
from cosim.episode import TownAssets  # noqa: E402
from cosim.preview import preview  # noqa: E402
from cosim.render import Renderer  # noqa: E402


def main() -> None:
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
    emit("render", **out)


if __name__ == "__main__":
    main()
