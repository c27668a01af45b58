"""numba kernel of the interest points: the strongest corners first, each far enough from the
stronger ones kept (see :func:`pipeline.features.detect`)."""

from __future__ import annotations

import numpy as np
from numba import njit

#: corners kept per grid cell of the spread test (a cell is min_distance wide, so it holds at
#: most a handful of corners at least min_distance apart; more only for min_distance < 1 px)
CELL_CAPACITY = 16


@njit(cache=True, nogil=True)
def _spread(us, vs, min_distance, n_max, height, width, keep):
    """Greedy spatial spread: walk the candidates in the given order (strongest first) and keep
    each one farther than ``min_distance`` px from every candidate kept before it, until
    ``n_max`` are kept. A grid of ``max(min_distance, 1)`` px cells holds the kept ones, so a
    candidate is compared with the 3x3 cells around its own only.

    us, vs (K,) float64 pixel columns / rows; keep (K,) int64 out: the indices kept, in order.
    Returns how many were written.
    """
    cell = max(min_distance, 1.0)
    gw = int(width / cell) + 1
    gh = int(height / cell) + 1
    count = np.zeros((gh, gw), dtype=np.int64)
    store = np.zeros((gh, gw, CELL_CAPACITY), dtype=np.int64)
    md2 = min_distance * min_distance
    m = 0
    for k in range(us.shape[0]):
        if m >= n_max:
            break
        u = us[k]
        v = vs[k]
        gx = int(u / cell)
        gy = int(v / cell)
        free = True
        for yy in range(max(gy - 1, 0), min(gy + 2, gh)):
            for xx in range(max(gx - 1, 0), min(gx + 2, gw)):
                for q in range(count[yy, xx]):
                    o = store[yy, xx, q]
                    du = us[o] - u
                    dv = vs[o] - v
                    if du * du + dv * dv < md2:
                        free = False
                        break
                if not free:
                    break
            if not free:
                break
        if not free:
            continue
        keep[m] = k
        m += 1
        if count[gy, gx] < CELL_CAPACITY:
            store[gy, gx, count[gy, gx]] = k
            count[gy, gx] += 1
    return m
