"""What people walking cost, measured in one run on the same episodes (downtown, medium traffic):

- the closed loop's real-time factor (oracle in process, a camera frame drawn at every replan as
  for a camera agent) with the people walking and without them (`EpisodeConfig.pedestrians`);
- the renderer's frames per second at 640x480 on the same worlds (day and rain), with the people
  drawn and without them.
Target: the loop with people at >= 0.7 of the loop without them.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread  # noqa: E402

from cosim.closed_loop import run_episode  # noqa: E402
from cosim.episode import Episode, EpisodeConfig, TownAssets  # noqa: E402
from cosim.render import Renderer  # noqa: E402
from cosim.transport import InProcTransport  # noqa: E402
from lego_drive.agents import make_agent  # noqa: E402
from lego_protocol.commands import parse_steps  # noqa: E402

TOWN, TRAFFIC = "downtown", "medium"
EPISODES = [("Go straight at the intersection", 0), ("Turn right at the next intersection", 1),
            ("Stop at the bus stop", 2), ("Keep the lane", 3), ("Park in the parking area", 4),
            ("Turn left at the next intersection", 5)]


def loop_rate(assets: TownAssets, people: bool) -> tuple[float, int, int]:
    sim = wall = 0.0
    hits = seen = 0
    for i, (cmd, seed) in enumerate(EPISODES):
        cfg = EpisodeConfig(town=TOWN, command=cmd, traffic=TRAFFIC, seed=seed, max_sim_s=30.0,
                            run_id=f"bench-{i}", pedestrians=people)
        r = run_episode(cfg, InProcTransport(make_agent("oracle", wants_frames=True)), assets).to_dict()
        if r["termination"] == "error":
            raise SystemExit(f"episode failed: {r['error']}")
        sim += r["sim_seconds"]
        wall += r["loop_wall_seconds"]
        hits += r["infractions"]["collisions_pedestrian"]
        seen += r["infractions"]["crossing_not_yielded"]
    return sim / wall, hits, seen


def render_fps(assets: TownAssets, look: str, people: bool, frames: int = 60) -> tuple[float, int]:
    cfg = EpisodeConfig(town=TOWN, command="Keep the lane", traffic=TRAFFIC, seed=2, weather=look)
    ep = Episode.start(cfg, assets, parse_steps(cfg.command))
    try:
        w, e = ep.world, ep.world.ego
        users = w.road_users() if people else w.vehicles()
        r = Renderer(assets.scene, ep.camera, look, cache=assets.render_cache)
        pose = (e.x_m, e.y_m, e.yaw_rad)
        r.render(pose, users, w.tl_states())
        t0 = time.perf_counter()
        for k in range(frames):
            r.render(pose, users, w.tl_states(), frame_index=k, with_labels=False)
        return frames / (time.perf_counter() - t0), sum(u.cls == "pedestrian" for u in users)
    finally:
        ep.close()


def main() -> None:
    single_thread()
    assets = TownAssets.load(TOWN)
    with_people, hits, not_yielded = loop_rate(assets, True)
    without, _, _ = loop_rate(assets, False)
    out = {"town": TOWN, "traffic": TRAFFIC, "episodes": len(EPISODES),
           "loop_with_people_x_realtime": round(with_people, 1), "loop_without_x_realtime": round(without, 1),
           "loop_ratio": round(with_people / without, 3), "oracle_pedestrian_collisions": hits,
           "oracle_crossings_not_yielded": not_yielded}
    for look in ("day", "rain"):
        fps_people, n = render_fps(assets, look, True)
        fps_none, _ = render_fps(assets, look, False)
        out[f"render_{look}_fps_with_people"] = round(fps_people, 1)
        out[f"render_{look}_fps_without"] = round(fps_none, 1)
        out[f"render_{look}_ratio"] = round(fps_people / fps_none, 3)
        out["people_in_the_world"] = n
    emit("pedestrians", **out)


if __name__ == "__main__":
    main()
