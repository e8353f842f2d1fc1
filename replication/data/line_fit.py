"""A line through hand-picked points: the Gaussian-weighted local-polynomial moving average.

The lane reconstruction (:mod:`replication.processing.lane_reconstruction`)
rebuilds each marking line from the points picked on the image with it, and
the real Freeway B road (:mod:`replication.data.freeway_b`) draws its centre
line with it; both read it from here.
"""

from __future__ import annotations

import numpy as np


def smooth_line(s_pts: np.ndarray, r_pts: np.ndarray, grid: np.ndarray, bandwidth: float,
                degree: int = 1) -> np.ndarray:
    """Gaussian-weighted local-polynomial moving average of points ``(s, r)`` evaluated at ``grid``.

    ``bandwidth`` is the Gaussian sd (m), ``degree`` the local polynomial (1:
    local-linear, 2: local-quadratic). A local fit (instead of a plain weighted
    mean) keeps straight lines (and, for degree 2, parabolic arcs) exact up to
    the ends, where a plain moving average is biased towards the interior and,
    on a bend, towards the chord.
    """
    s_pts, r_pts, grid = (np.asarray(a, float) for a in (s_pts, r_pts, grid))
    if len(s_pts) < 2 or bandwidth <= 0:
        return np.full(len(grid), float(np.mean(r_pts)))
    out = np.empty(len(grid))
    for i, g in enumerate(grid):
        w = np.exp(-0.5 * ((s_pts - g) / bandwidth) ** 2)
        sw = np.sqrt(w)
        x = (s_pts - g) / bandwidth
        deg = degree
        while True:
            a = np.vander(x, deg + 1) * sw[:, None]
            coef, _, rank, _ = np.linalg.lstsq(a, r_pts * sw, rcond=None)
            if rank == deg + 1 or deg == 0:
                break
            deg -= 1                              # too few distinct points in the window: lower the degree
        out[i] = coef[-1]
    return out
