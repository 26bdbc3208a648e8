"""Frenet frame of a reference line: Cartesian <-> (s along, d to the left), vectorised."""
from __future__ import annotations

import numpy as np

from lego_protocol import geometry as geo


class FrenetFrame:
    def __init__(self, centre: np.ndarray, s_offset_m: float = 0.0):
        """`centre` (N, 2); `s_offset_m` is the arc length of its first vertex (e.g. -50 behind the ego)."""
        self.centre = geo.dedupe(geo.as_points(centre))
        if len(self.centre) < 2:
            raise ValueError("a Frenet frame needs a reference line of at least two distinct points")
        self.s0 = s_offset_m
        self._line = geo.PreparedPolyline(self.centre)  # its segments and arc lengths, worked out once

    def to_frenet(self, xy) -> tuple[np.ndarray, np.ndarray]:
        s, d = self._line.project(xy)
        return s + self.s0, d

    def to_cartesian(self, s, d) -> tuple[np.ndarray, np.ndarray]:
        """Points and the reference heading at (s, d)."""
        p, h = self._line.interpolate(np.asarray(s, float) - self.s0)
        d = np.asarray(d, float).reshape(-1)
        n = np.stack([-np.sin(h), np.cos(h)], axis=1)
        return p + d[:, None] * n, h

    def heading(self, s) -> np.ndarray:
        return self._line.interpolate(np.asarray(s, float) - self.s0)[1]

    def curvature(self, s, ds: float = 1.0) -> np.ndarray:
        """Signed curvature (1/m, left positive) of the circle through the points at s - ds, s, s + ds."""
        s = np.asarray(s, float).reshape(-1) - self.s0
        a, _ = self._line.interpolate(s - ds)
        b, _ = self._line.interpolate(s)
        c, _ = self._line.interpolate(s + ds)
        ab, bc, ac = b - a, c - b, c - a
        cross = ab[:, 0] * bc[:, 1] - ab[:, 1] * bc[:, 0]
        denom = np.linalg.norm(ab, axis=1) * np.linalg.norm(bc, axis=1) * np.linalg.norm(ac, axis=1)
        return np.where(denom > 1e-12, 2.0 * cross / np.maximum(denom, 1e-12), 0.0)


def quintic(d0: float, dd0: float, ddd0: float, d1: float, length: float):
    """Coefficients of d(u), u in [0, length], from (d0, d0', d0'') to (d1, 0, 0)."""
    L = max(length, 1e-3)
    A = np.array([[L**3, L**4, L**5], [3 * L**2, 4 * L**3, 5 * L**4], [6 * L, 12 * L**2, 20 * L**3]])
    b = np.array([d1 - (d0 + dd0 * L + ddd0 * L**2 / 2), -(dd0 + ddd0 * L), -ddd0])
    c3, c4, c5 = np.linalg.solve(A, b)
    return np.array([d0, dd0, ddd0 / 2, c3, c4, c5])


def eval_quintic(c: np.ndarray, u, length: float) -> np.ndarray:
    u = np.clip(np.asarray(u, float), 0.0, length)
    return sum(c[i] * u**i for i in range(6))
