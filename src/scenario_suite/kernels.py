"""Which SIMD kernels numpy and torch run: the `lego-drive` command pins them to AVX2's on x86-64.

Both choose their kernels by the processor's instruction sets at import, and their AVX-512 kernels
round some float results otherwise than their AVX2 ones. On an AVX-512 machine the shipped recipe's
dataset hashed `324d837a…` where AVX2 machines drew `e31a0037…`; with numpy's AVX-512 kernels off it
drew `e31a0037…` there too, and torch's goal network gave other logits for the same input. Pinned, an
AVX-512 machine computes what an AVX2 one does (docs/dataset.md, "Same commit, same libraries").
Nothing here imports numpy or torch: the pins act only if set before they are imported.
"""
from __future__ import annotations

import os
import platform

# numpy: its dispatch targets above AVX2 (X86_V3); torch: the highest kernel set its own kernels may
# use, and the highest its oneDNN convolutions may (chosen apart: with ATEN's pinned alone, the goal
# network's logits still moved with ONEDNN_MAX_CPU_ISA)
X86_PINS = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR", "ATEN_CPU_CAPABILITY": "avx2",
            "ONEDNN_MAX_CPU_ISA": "AVX2"}


def pin_kernels(environ=None, machine: str | None = None) -> dict:
    """Set `X86_PINS` in `environ` (default `os.environ`) where they are unset, on x86-64 only (the names
    are x86's); a value the user set wins. Child processes (suite workers, agents) inherit them.
    Returns the pins in effect."""
    environ = os.environ if environ is None else environ
    machine = (machine or platform.machine()).lower()
    if machine not in ("x86_64", "amd64"):
        return {}
    return {name: environ.setdefault(name, value) for name, value in X86_PINS.items()}


def kernels_in_use() -> dict:
    """What this process runs: numpy's dispatch targets that are on, torch's CPU capability, and the
    highest kernel set torch's oneDNN may use where it is capped (by `ONEDNN_MAX_CPU_ISA`)."""
    out = {}
    if os.environ.get("ONEDNN_MAX_CPU_ISA"):
        out["onednn_max_isa"] = os.environ["ONEDNN_MAX_CPU_ISA"]
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

        out["numpy"] = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    except ImportError:  # another numpy layout: say nothing rather than guess
        pass
    try:
        import torch

        out["torch"] = torch.backends.cpu.get_cpu_capability()
    except ImportError:
        pass
    return out
