"""Where an episode's wall time goes: milliseconds of wall time per simulated second, by part, for the
oracle (no frames), the oracle with a camera frame at every replan (a camera agent's loop) and the
learned agent, each in process on `bench/loop.py`'s six grid episodes, at light and medium traffic,
with the people walking and without them. One JSON line; `--table` also prints it as markdown
(docs/performance.md holds the tables before and after).

Each part is timed by a thin perf_counter wrapper around the function that does it, exclusive of the
parts inside it (SUMO's step is not counted again in the world's step). What the loop spends outside
every named part is `other` (the loop itself, the trace, events). The zenoh loop adds the codec's
second half and the transport on top of this (`bench/loop.py` measures it as a ratio); the agent's own
time is the same in either.

    python bench/profile_loop.py [--table] [--agents oracle,frames,learned] [--traffic light,medium]
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread  # noqa: E402
from loop import EPISODES, TOWN  # noqa: E402

import libsumo  # noqa: E402

import cosim.checks as checks  # noqa: E402
import cosim.closed_loop as closed_loop  # noqa: E402
import cosim.controller as controller  # noqa: E402
import cosim.episode as episode  # noqa: E402
import cosim.world as world  # noqa: E402
from cosim.closed_loop import run_episode  # noqa: E402
from cosim.episode import EpisodeConfig, TownAssets  # noqa: E402
from cosim.transport import InProcTransport  # noqa: E402
from lego_drive.agents import make_agent  # noqa: E402
from lego_protocol import codec  # noqa: E402

# (owner, attribute, part): what is timed, outermost first
PARTS = [
    (closed_loop.EpisodeRunner, "run", "loop"),
    (libsumo, "simulationStep", "sumo_step"),
    (world.World, "_push_ego", "ego_push"),
    (world.World, "_update_ego_lane", "ego_lane"),
    (world.World, "_track_departed", "departures"),
    (world.World, "_subscribe_departed", "departures"),  # its name before (a profile of an older checkout)
    (world.World, "snapshot", "snapshot"),
    (episode.Episode, "render", "render"),
    (episode.Episode, "observe", "observation"),
    (episode.Episode, "_judge", "judge"),
    (codec, "encode", "codec"),
    (codec, "decode", "codec"),
    (codec.Decoder, "__call__", "codec"),
    (closed_loop.PlanPipeline, "tick", "plan_install"),
    (controller.TrackingController, "command", "controller"),
    (episode, "bicycle_step", "controller"),
] + [(c, "update", f"check_{c.__name__.removesuffix('Check').lower()}") for c in checks.CHECKS]


class Timer:
    """Exclusive wall time per part: a part's clock stops while a part inside it runs."""

    def __init__(self):
        self.total: Counter = Counter()
        self._stack: list[list] = []  # [part, started, time spent in parts inside]

    @contextmanager
    def part(self, name: str):
        frame = [name, time.perf_counter(), 0.0]
        self._stack.append(frame)
        try:
            yield
        finally:
            self._stack.pop()
            spent = time.perf_counter() - frame[1]
            self.total[name] += spent - frame[2]
            if self._stack:
                self._stack[-1][2] += spent

    def wrap(self, owner, attr: str, name: str) -> None:
        fn = getattr(owner, attr, None)
        if fn is None:
            return

        def timed(*a, **k):
            with self.part(name):
                return fn(*a, **k)
        setattr(owner, attr, timed)


class TimedAgent:
    """The agent, its calls timed as the part `agent`."""

    def __init__(self, agent, timer: Timer):
        self.agent, self.timer = agent, timer
        self.wants_frames = getattr(agent, "wants_frames", False)

    def __call__(self, obs):
        with self.timer.part("agent"):
            return self.agent(obs)

    def __getattr__(self, name):
        return getattr(self.agent, name)


AGENTS = {"oracle": ("oracle", {}), "frames": ("oracle", {"wants_frames": True}), "learned": ("lego-drive", {})}


def profile(assets: TownAssets, timer: Timer, agent: str, traffic: str, people: bool) -> dict:
    """ms of wall time per simulated second by part, over the six episodes."""
    name, options = AGENTS[agent]
    timer.total.clear()
    sim = 0.0
    for i, (cmd, seed) in enumerate(EPISODES):
        cfg = EpisodeConfig(town=TOWN, command=cmd, traffic=traffic, seed=seed, max_sim_s=30.0,
                            run_id=f"profile-{i}", pedestrians=people)
        r = run_episode(cfg, InProcTransport(TimedAgent(make_agent(name, **options), timer)), assets).to_dict()
        if r["termination"] == "error":
            raise SystemExit(f"episode failed: {r['error']}")
        sim += r["sim_seconds"]
    loop = timer.total.pop("loop")
    out = {k: round(1000 * v / sim, 3) for k, v in timer.total.most_common()}
    out["other"] = round(1000 * loop / sim, 3)
    out["total"] = round(sum(out.values()), 3)
    out["x_realtime"] = round(1000 / out["total"], 1)
    return out


def table(result: dict) -> str:
    cols = [(a, t, p) for a in result["agents"] for t in result["traffic"] for p in ("people", "no_people")]
    parts = sorted({k for c in cols for k in result[c[0]][c[1]][c[2]]} - {"total", "x_realtime"},
                   key=lambda k: -max(result[a][t][p].get(k, 0) for a, t, p in cols))
    head = "| ms per sim s | " + " | ".join(f"{a} {t} {'+' if p == 'people' else '-'}people" for a, t, p in cols)
    rows = [head + " |", "|" + " --- |" * (len(cols) + 1)]
    for k in parts + ["total", "x_realtime"]:
        rows.append(f"| {k} | " + " | ".join(str(result[a][t][p].get(k, "")) for a, t, p in cols) + " |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", default="oracle,frames,learned")
    ap.add_argument("--traffic", default="light,medium")
    ap.add_argument("--table", action="store_true")
    args = ap.parse_args()
    single_thread()
    timer = Timer()
    for owner, attr, name in PARTS:
        timer.wrap(owner, attr, name)
    assets = TownAssets.load(TOWN)
    run_episode(EpisodeConfig(town=TOWN, command=EPISODES[0][0], max_sim_s=2.0),
                InProcTransport(make_agent("oracle")), assets)  # the town's render cache, built once
    agents, traffic = args.agents.split(","), args.traffic.split(",")
    result = {"town": TOWN, "episodes": len(EPISODES), "agents": agents, "traffic": traffic}
    for a in agents:
        result[a] = {t: {"people": profile(assets, timer, a, t, True), "no_people": profile(assets, timer, a, t, False)}
                     for t in traffic}
    emit("profile_loop", **result)
    if args.table:
        print(table(result))


if __name__ == "__main__":
    main()
