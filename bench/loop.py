"""Closed-loop speed, simulated seconds per wall second, measured in one run on the same episodes:

- raw:          libsumo stepping the same traffic (vehicles, cyclists and the people walking, as an
                episode has them), no readout, no ego (the targets' reference: measured before and
                after the loops, the faster kept); without the people, to show what SUMO's
                striping model costs; and with every road user subscribed to, as `World` did
                before 2026-12-18, to show what that cost;
- world_render: the episode loop (world, Snapshot, frames at 2 Hz, codec, controller) with a
                trivial agent that answers a straight cruise, so planning costs nothing;
- inproc:       the same loop with the oracle agent in-process;
- zenoh:        the full loop with the oracle agent in a second process over zenoh (secure, the
                default: authenticated router, access rules, signed plans). The oracle
                reads no camera frames, so (by design) none are drawn for it (its camera strip is
                drawn only if the episode's pictures are written);
- zenoh_plain:  the same without security (peers, no authentication): what security costs;
- zenoh_frames: the same, with the oracle asking for a JPEG frame at every replan, as a
                camera-based agent does (secure, and plain for the ratio);
- zenoh_learned: the learned LeGo-Drive agent (goal network, NeuralPlanner; camera frame at
                every replan, no goal hint) in its own process over zenoh, on 1 torch thread;
                with its step time (median and 99th percentile of the episodes' plans).
- with_pedestrians: downtown, medium traffic, the in-process oracle with a frame at every replan,
                with the people walking and without them (bench/pedestrians.py's loop; target:
                >= 0.7 of the loop without them).
Loop times exclude SUMO start-up, warm-up and the agent process start. The grid town has
sidewalks, people and cyclists since the living street: its figures include them.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread  # noqa: E402
from pedestrians import TOWN as PEOPLE_TOWN, TRAFFIC as PEOPLE_TRAFFIC, loop_rate as people_loop_rate  # noqa: E402

import numpy as np  # noqa: E402

from cosim.closed_loop import run_episode  # noqa: E402
from cosim.episode import EpisodeConfig, TownAssets, episode_demand, seed_streams  # noqa: E402
from lego_protocol.messages import Plan  # noqa: E402
from cosim.scenario import plan_scenario  # noqa: E402
from lego_protocol.commands import parse_atomic  # noqa: E402
from cosim.transport import InProcTransport  # noqa: E402
from cosim.world import World  # noqa: E402
from scenario_suite.runner import ZenohOptions, run_single  # noqa: E402
from sumo_scenarios.demand import routes_xml  # noqa: E402

TOWN = "grid"
DENSITIES = ("light", "medium")  # light is the project's default (CLI, demo, acceptance suite)
# issue 24's targets: the oracle over zenoh at half of SUMO alone stepping the same traffic; a camera
# agent's loop (a JPEG frame at every replan) and the learned agent's in real-time factors
FRAMES_TARGET_X = {"light": 150.0, "medium": 120.0}
LEARNED_TARGET_X = 50.0
EPISODES = [("Stop at the bus stop", 0), ("Park in the parking area", 1), ("Turn left at the next intersection", 2),
            ("Stop at the cafe", 3), ("Switch to the left lane", 4), ("Park behind the car in front", 5)]


class Cruise:
    """Answers a straight 8 m/s cruise at once, and reads the frames as a camera agent would."""

    wants_frames = True

    def __call__(self, obs) -> Plan:
        return cruise(obs)


def cruise(obs) -> Plan:
    t = np.arange(61) * 0.1
    v = np.full_like(t, 8.0)
    return Plan(obs.run_id, obs.step, t, 8.0 * t, np.zeros_like(t), v, 0.0, 0.0, False, agent="cruise")


def raw_rate(assets: TownAssets, traffic: str, steps: int = 3000, people: bool = True,
             subscribed: bool = False) -> tuple[float, int, int]:
    """SUMO alone stepping an episode's traffic (the first episode's seed: its vehicles, cyclists and,
    with `people`, the people walking), no ego, nothing read: (x real time, vehicles, people). With
    `subscribed`, every road user is subscribed to as `World` did until 2026-12-18 (what that cost)."""
    cfg = EpisodeConfig(town=TOWN, command=EPISODES[0][0], traffic=traffic, seed=0, max_sim_s=steps * 0.1,
                        pedestrians=people)
    rng = seed_streams(cfg.seed)
    scen = plan_scenario(assets.scene, parse_atomic(cfg.command), rng["scenario"])
    trips, walks = episode_demand(cfg, assets, rng)
    w = World(assets.town, assets.scene)
    w.start(routes_xml(assets.netmap, trips, scen.parked, walks), 1)
    try:
        w.warmup(cfg.warmup_s)
        n_veh, n_people = len(w.sumo.vehicle.getIDList()), len(w.sumo.person.getIDList())
        spent = 0.0
        if subscribed:
            _subscribe(w, w.sumo.vehicle.getIDList(), w.sumo.person.getIDList())
        for _ in range(steps):
            t0 = time.perf_counter()
            w.sumo.simulationStep()
            spent += time.perf_counter() - t0
            if subscribed:
                _subscribe(w, w.sumo.simulation.getDepartedIDList(), w.sumo.simulation.getDepartedPersonIDList())
        return steps * 0.1 / spent, n_veh, n_people
    finally:
        w.close()


def _subscribe(w: World, vehicles, people) -> None:
    """Each of them subscribed to the variables `World` reads of them."""
    for vid in vehicles:
        w.sumo.vehicle.subscribe(vid, w._vars)
    for pid in people:
        w.sumo.person.subscribe(pid, w._person_vars)


def loop_rate(assets, mode: str, traffic: str, options: dict | None = None, agent: str = "oracle",
              plan_ms: list | None = None, secure: bool = True, startup_s: list | None = None) -> tuple[float, float]:
    """(x real time of the loop, x real time counting the agent process's start); `startup_s` gets each
    episode's start-up (net load, demand, SUMO's start and warm-up, spawn, renderer: its wall time
    outside the loop)."""
    sim = wall = wall_total = 0.0
    for i, (cmd, seed) in enumerate(EPISODES):
        cfg = EpisodeConfig(town=TOWN, command=cmd, traffic=traffic, seed=seed, max_sim_s=30.0, run_id=f"bench-{i}")
        if mode == "world_render":
            r = run_episode(cfg, InProcTransport(Cruise()), assets).to_dict()
        else:
            t0 = time.perf_counter()
            r = run_single(cfg, agent, mode, assets=assets, agent_options=options, zenoh=ZenohOptions(secure=secure))
            wall_total += time.perf_counter() - t0
        if r["termination"] == "error":
            raise SystemExit(f"episode failed: {r['error']}")
        sim += r["sim_seconds"]
        wall += r["loop_wall_seconds"]
        if plan_ms is not None:
            plan_ms.append((r["plan_ms_p50"], r["plan_ms_p99"]))
        if startup_s is not None:
            startup_s.append(r["wall_seconds"] - r["loop_wall_seconds"])
    return sim / wall, sim / wall_total if wall_total else 0.0


def main() -> None:
    single_thread()
    assets = TownAssets.load(TOWN)
    out = {"town": TOWN, "episodes": len(EPISODES), "plan_latency_s": EpisodeConfig().plan_latency_s}
    for traffic in DENSITIES:
        raw_first, n_veh, n_people = raw_rate(assets, traffic)
        raw_empty, _, _ = raw_rate(assets, traffic, people=False)
        raw_subscribed, _, _ = raw_rate(assets, traffic, subscribed=True)
        wr, _ = loop_rate(assets, "world_render", traffic)
        starts: list = []
        ip, _ = loop_rate(assets, "inproc", traffic, startup_s=starts)
        start_s = float(np.median(starts))
        start_share = start_s / (start_s + 20.0 / ip)  # of a 20 s episode's wall time
        zn, zn_total = loop_rate(assets, "zenoh", traffic)
        ipf, _ = loop_rate(assets, "inproc", traffic, {"wants_frames": True})
        znf, _ = loop_rate(assets, "zenoh", traffic, {"wants_frames": True})
        zp, _ = loop_rate(assets, "zenoh", traffic, secure=False)
        zpf, _ = loop_rate(assets, "zenoh", traffic, {"wants_frames": True}, secure=False)
        steps: list = []
        zl, _ = loop_rate(assets, "zenoh", traffic, agent="lego-drive", plan_ms=steps)
        # the reference again after the loops, the faster of the two kept: on a shared machine a
        # single measurement taken in a slow minute would flatter every ratio against it
        raw_last, _, _ = raw_rate(assets, traffic)
        raw = max(raw_first, raw_last)
        target_frames = FRAMES_TARGET_X[traffic]
        out[traffic] = {"vehicles": n_veh, "people": n_people, "raw_sumo_x_realtime": round(raw, 1),
                        "raw_sumo_before_after_loops_x_realtime": [round(raw_first, 1), round(raw_last, 1)],
                        "raw_sumo_without_people_x_realtime": round(raw_empty, 1),
                        "raw_sumo_everyone_subscribed_x_realtime": round(raw_subscribed, 1),
                        "world_render_x_realtime": round(wr, 1), "inproc_oracle_x_realtime": round(ip, 1),
                        "zenoh_oracle_x_realtime": round(zn, 1),
                        "zenoh_oracle_incl_process_start_x_realtime": round(zn_total, 1),
                        "inproc_oracle_frames_every_replan_x_realtime": round(ipf, 1),
                        "zenoh_oracle_frames_every_replan_x_realtime": round(znf, 1),
                        "zenoh_plain_oracle_x_realtime": round(zp, 1),
                        "zenoh_plain_oracle_frames_every_replan_x_realtime": round(zpf, 1),
                        "secure_vs_plain_ratio": round(zn / zp, 3),
                        "secure_vs_plain_frames_ratio": round(znf / zpf, 3),
                        "security_within_5pct": min(zn / zp, znf / zpf) >= 0.95,
                        "zenoh_learned_x_realtime": round(zl, 1),
                        "learned_step_ms_p50": round(float(np.median([a for a, _ in steps])), 1),
                        "learned_step_ms_p99": round(float(np.max([b for _, b in steps])), 1),
                        "learned_vs_oracle_zenoh_ratio": round(zl / zn, 3), "learned_meets_10x": zl >= 10,
                        "zenoh_vs_raw_ratio": round(zn / raw, 4), "zenoh_vs_inproc_ratio": round(zn / ip, 3),
                        "oracle_meets_half_of_raw": zn >= 0.5 * raw,
                        "episode_startup_ms": round(1000 * start_s, 1),
                        "startup_share_of_20s_episode": round(start_share, 3), "startup_meets_10pct": start_share < 0.1,
                        "frames_meets_target": znf >= target_frames, "frames_target_x_realtime": target_frames,
                        "learned_meets_50x": zl >= LEARNED_TARGET_X}
    people_assets = TownAssets.load(PEOPLE_TOWN)
    with_people, hits, _ = people_loop_rate(people_assets, True)
    without, _, _ = people_loop_rate(people_assets, False)
    out["with_pedestrians"] = {"town": PEOPLE_TOWN, "traffic": PEOPLE_TRAFFIC,
                               "inproc_oracle_frames_x_realtime": round(with_people, 1),
                               "without_pedestrians_x_realtime": round(without, 1),
                               "ratio": round(with_people / without, 3), "meets_0_7": with_people / without >= 0.7,
                               "pedestrian_collisions": hits}
    emit("loop", **out)


if __name__ == "__main__":
    main()
