"""Shared helpers for the benchmarks: quiet threads, timing, one JSON line out."""
from __future__ import annotations

import json
import os
import platform
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def single_thread() -> None:
    import cv2

    cv2.setNumThreads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def timed(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def emit(name: str, **fields) -> None:
    fields = {"bench": name, **fields, "python": platform.python_version(), "cpus": os.cpu_count()}
    print(json.dumps(fields))
    sys.stdout.flush()
