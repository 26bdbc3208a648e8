"""Shared helpers for the benchmarks: quiet threads, timing, one JSON line out."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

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


def worktree(rev: str, where: Path) -> Path:
    """A git worktree of `rev` under `where` (made once, then reused), to run another revision's code."""
    sha = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout.strip()
    tree = where / f"tree-{sha[:10]}"
    if not tree.exists():
        where.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), sha], cwd=ROOT, check=True,
                       capture_output=True)
    return tree
