"""Bernstein polynomial basis over a horizon and its time derivatives, sampled at fixed times."""
from __future__ import annotations

from math import comb

import numpy as np


def bernstein(order: int, horizon_s: float, n_samples: int) -> tuple[np.ndarray, ...]:
    """(t, P, Pd, Pdd, Pddd): samples (N,) and basis matrices (N, order+1) for x, x', x'', x'''."""
    t = np.linspace(0.0, horizon_s, n_samples)
    tau = t / horizon_s

    def B(n: int, i: int) -> np.ndarray:
        if i < 0 or i > n:
            return np.zeros_like(tau)
        return comb(n, i) * tau**i * (1 - tau) ** (n - i)

    n = order
    P = np.stack([B(n, i) for i in range(n + 1)], axis=1)

    def deriv(k: int) -> np.ndarray:
        # k-th derivative of a degree-n Bernstein basis: n!/(n-k)! * sum_j (-1)^(k-j) C(k,j) B_{n-k, i-j}
        scale = np.prod([n - m for m in range(k)]) / horizon_s**k
        cols = []
        for i in range(n + 1):
            acc = np.zeros_like(tau)
            for j in range(k + 1):
                acc += (-1) ** (k - j) * comb(k, j) * B(n - k, i - j)
            cols.append(scale * acc)
        return np.stack(cols, axis=1)

    return t, P, deriv(1), deriv(2), deriv(3)
