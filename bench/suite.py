"""Suite throughput and the cost of live monitoring, in one run:

- episodes per minute of the regression suite (oracle) with 1 and 2 workers on the same
  episodes (`--sample K`: every K-th episode, default 6, so the run takes minutes, not half an
  hour; `--sample 1` is the whole suite), and the speed-up;
- the loop's real-time factor (simulated s per loop wall s) on the same 24 episodes, in-process:
  with no zenoh hub at all, with the suite's hub publishing and nobody listening, and with a
  monitor subscribed to everything; the ratios against the first.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit  # noqa: E402

from scenario_suite.batch import run_suite  # noqa: E402
from scenario_suite.suite import Suite, load_suite  # noqa: E402


@dataclass
class Sampled(Suite):
    """The suite with every `every`-th of its episodes (same ids, same configs)."""

    every: int = 1
    limit: int = 0

    def episodes(self):
        eps = super().episodes()[:: self.every]
        return eps[: self.limit] if self.limit else eps


def sample(suite: Suite, every: int, limit: int = 0) -> Sampled:
    return Sampled(**asdict(suite), every=every, limit=limit)


def throughput(suite, workers: int, root: Path) -> tuple[float, int]:
    out = root / f"w{workers}"
    t0 = time.perf_counter()
    rs = run_suite(suite, out, workers=workers, progress=False, monitor=False, media=False)
    return time.perf_counter() - t0, len(rs)


def rtf(results) -> float:
    return sum(r["sim_seconds"] for r in results) / sum(r["loop_wall_seconds"] for r in results)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sample", type=int, default=6)
    ap.add_argument("--monitor-episodes", type=int, default=24)
    args = ap.parse_args()
    suite = load_suite("regression")
    sampled = sample(suite, args.sample)
    root = Path(tempfile.mkdtemp(prefix="bench-suite-"))
    try:
        wall1, n = throughput(sampled, 1, root)
        wall2, _ = throughput(sampled, 2, root)
        small = sample(replace(suite, weather=["day"]), 4, args.monitor_episodes)
        plain = run_suite(small, root / "plain", progress=False, monitor=False, media=False)
        hub = run_suite(small, root / "hub", progress=False, monitor=True, media=False)
        from lego_protocol.access import Grant
        from lego_protocol.client import MonitorClient

        box = {}
        import threading

        def watch():
            g = root / "watched" / "monitor.grant.json"
            while not g.exists():
                time.sleep(0.005)
            box["mon"] = MonitorClient(Grant.from_json(g.read_text()))

        th = threading.Thread(target=watch)
        th.start()
        watched = run_suite(small, root / "watched", progress=False, monitor=True, media=False)
        th.join()
        seen = box["mon"].messages.qsize() if "mon" in box else 0
        if "mon" in box:
            box["mon"].close()
        emit("suite", episodes=n, sample_every=args.sample, suite_episodes=len(suite.episodes()),
             workers_1_episodes_per_min=round(60 * n / wall1, 1), workers_2_episodes_per_min=round(60 * n / wall2, 1),
             speedup_2_workers=round(wall1 / wall2, 3),
             regression_suite_minutes_2_workers=round(len(suite.episodes()) / (60 * n / wall2), 1),
             rtf_no_hub=round(rtf(plain), 2), rtf_hub_nobody_listening=round(rtf(hub), 2),
             rtf_monitor_listening=round(rtf(watched), 2),
             ratio_hub_vs_none=round(rtf(hub) / rtf(plain), 3), ratio_listening_vs_none=round(rtf(watched) / rtf(plain), 3),
             monitor_messages_seen=seen, monitor_episodes=len(watched))
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
