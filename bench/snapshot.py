"""The snapshot's cost, reading in full only the road users near the ego (`World.persons_near`,
`vehicles_near`) against reading everyone first (what it did before 859c8ca), timed in one process on
the same world states: at every step of `bench/loop.py`'s six grid episodes with people walking,
both are built from a fresh step cache, alternating which goes first, and must agree. One JSON
line: ms per snapshot each way and their ratio, per traffic density. A ratio within one run is
what to read (the machine moves absolute times by 2x between days).

    python bench/snapshot.py [--traffic light,medium]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread  # noqa: E402
from loop import EPISODES, TOWN  # noqa: E402

from cosim.closed_loop import EpisodeRunner  # noqa: E402
from cosim.episode import Episode, EpisodeConfig, TownAssets  # noqa: E402
from cosim.transport import InProcTransport  # noqa: E402
from lego_drive.agents import make_agent  # noqa: E402
from lego_protocol.commands import parse_steps  # noqa: E402


def _fresh(w) -> None:
    """Forget what this step has read, as if nothing had asked yet."""
    w._step_cache = {}
    w._persons = w._vehicles = None


def measure(assets: TownAssets, traffic: str) -> dict:
    times: dict[str, list[float]] = {"near": [], "everyone": []}
    for cmd, seed in EPISODES:
        cfg = EpisodeConfig(town=TOWN, command=cmd, traffic=traffic, seed=seed, max_sim_s=30.0, pedestrians=True)
        ep = Episode.start(cfg, assets, parse_steps(cmd))
        step = [0]

        def check(w, _renderer, _goal):
            order = ("near", "everyone") if step[0] % 2 else ("everyone", "near")
            step[0] += 1
            seen = {}
            for way in order:
                _fresh(w)
                t0 = time.perf_counter()
                if way == "everyone":
                    w.persons()
                    w.vehicles()
                snap = w.snapshot()
                times[way].append(time.perf_counter() - t0)
                seen[way] = (snap.obstacles, snap.crossings)
            if seen["near"] != seen["everyone"]:
                raise SystemExit(f"the two snapshots differ at {w.sim_time_s} s of {cmd!r}")
            _fresh(w)

        try:
            EpisodeRunner(ep, InProcTransport(make_agent("oracle")), on_step=check).run()
        finally:
            ep.close()
    out = {way: round(1000 * statistics.mean(v), 3) for way, v in times.items()}
    return {"snapshots": len(times["near"]), "near_ms": out["near"], "everyone_ms": out["everyone"],
            "ratio": round(out["everyone"] / out["near"], 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--traffic", default="light,medium")
    args = ap.parse_args()
    single_thread()
    assets = TownAssets.load(TOWN)
    emit("snapshot", town=TOWN, episodes=len(EPISODES),
         **{t: measure(assets, t) for t in args.traffic.split(",")})


if __name__ == "__main__":
    main()
