"""numba kernels of the place classifier (:mod:`pipeline.place`): exact 1-NN scans.

Rows are scanned in blocks of ``_BLOCK`` values; a row is abandoned as soon as its partial distance
exceeds the best full distance so far (partial sums only grow, so the result is exact).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_BLOCK = 64


@njit(cache=True, nogil=True)
def _nearest_l1(train, query):
    """Index and L1 distance of the row of ``train`` (N, D) float32 nearest to ``query`` (D,)."""
    N, D = train.shape
    best = np.inf
    best_i = -1
    for i in range(N):
        row = train[i]
        acc = 0.0
        j = 0
        while j < D:
            end = min(j + _BLOCK, D)
            part = np.float32(0.0)
            for k in range(j, end):
                part += abs(row[k] - query[k])
            acc += part
            if acc >= best:
                break
            j = end
        if acc < best:
            best = acc
            best_i = i
    return best_i, best


@njit(cache=True, nogil=True)
def _nearest_l2(train, query):
    """Index and L2 distance of the row of ``train`` (N, D) float32 nearest to ``query`` (D,)."""
    N, D = train.shape
    best = np.inf
    best_i = -1
    for i in range(N):
        row = train[i]
        acc = 0.0
        j = 0
        while j < D:
            end = min(j + _BLOCK, D)
            part = np.float32(0.0)
            for k in range(j, end):
                d = row[k] - query[k]
                part += d * d
            acc += part
            if acc >= best:
                break
            j = end
        if acc < best:
            best = acc
            best_i = i
    return best_i, np.sqrt(best)
