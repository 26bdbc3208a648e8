"""Wall time of the held-out `test` benchmark (or `dev`) with one agent on 2 workers.

`python bench/benchmark.py [--suite test] [--agent lego-drive] [--workers 2] [--sample K]`
prints one JSON line: episodes, wall seconds, episodes per minute, success, and the run folder
(tables.md there). `--sample K` runs every K-th episode (a quick look; the README's figure is
the whole suite). Measure on a quiet machine: anything else running halves it.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit  # noqa: E402
from suite import sample  # noqa: E402

from scenario_suite.batch import run_suite  # noqa: E402
from scenario_suite.suite import finish_run, load_suite  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="test")
    ap.add_argument("--agent", default="lego-drive")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sample", type=int, default=1)
    ap.add_argument("--out", help="run folder (default: a temporary one)")
    args = ap.parse_args()
    suite = sample(replace(load_suite(args.suite), agent=args.agent), args.sample)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-benchmark-")) / suite.name
    t0 = time.perf_counter()
    rs = run_suite(suite, out, workers=args.workers, progress=False, monitor=False, media=False)
    wall = time.perf_counter() - t0
    finish_run(suite, out, rs)
    emit("benchmark", suite=suite.name, split=suite.split, agent=args.agent, workers=args.workers,
         sample=args.sample, episodes=len(rs), wall_s=round(wall, 1), episodes_per_min=round(60 * len(rs) / wall, 1),
         success_rate=round(sum(bool(r["success"]) for r in rs) / len(rs), 4),
         collisions=sum(int(r.get("collisions") or 0) for r in rs), out=str(out))


if __name__ == "__main__":
    main()
