"""Dataset generation throughput: kept frames per second with 1 and 2 worker processes, one run.

Each measurement makes the same 160 train + 40 val frame dataset at 640x480 from scratch in a
temporary folder (so both do identical work, and the content hashes must agree); the target is
the full 5500 frames in 15 minutes on the 2-core machine, i.e. 6.1 frames/s.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread  # noqa: E402

from scenario_suite.dataset.make import DatasetRequest, make_dataset  # noqa: E402

TRAIN, VAL = 160, 40
FULL = 5500
TARGET_S = 15 * 60


def main() -> None:
    single_thread()
    out: dict = {"frames": TRAIN + VAL, "resolution": "640x480"}
    hashes = []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            m = make_dataset(Path(d) / "ds", DatasetRequest(train=TRAIN, val=VAL, seed=0), workers=workers,
                             progress=False)
            dt = time.perf_counter() - t0
            hashes.append(m["content_hash"])
            out[f"frames_per_s_{workers}_worker{'s' if workers > 1 else ''}"] = round((TRAIN + VAL) / dt, 2)
            out[f"drives_{workers}"] = m["counts"]["train"]["drives"] + m["counts"]["val"]["drives"]
    best = out["frames_per_s_2_workers"]
    out["speedup_2_vs_1"] = round(best / out["frames_per_s_1_worker"], 2)
    out["full_5500_estimate_s"] = round(FULL / best, 1)
    out["target_s"] = TARGET_S
    out["meets_target"] = FULL / best <= TARGET_S
    out["same_hash_1_and_2_workers"] = hashes[0] == hashes[1]
    emit("dataset", **out)


if __name__ == "__main__":
    main()
