"""numba kernels of the place classifier (:mod:`pipeline.place`): exact 1-NN scans.

Rows are scanned in blocks of ``_BLOCK`` values; a row is abandoned as soon as its partial distance
exceeds the best full distance so far (partial sums only grow, so the result is exact).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_BLOCK = 64
#: let LLVM reorder float sums (vectorisation); the sums are float64 of float32 terms, so the
#: order changes a distance by ~1e-13 of its value, far below any distance difference that counts
_REASSOC = {"reassoc", "nsz", "arcp", "contract"}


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


@njit(cache=True, nogil=True)
def _sad_u8(train8, q8, out):
    """``out[i] = sum_k |train8[i, k] - q8[k]|`` (uint8 rows, uint32 sums).

    ``max - min`` in uint8 (not ``abs`` of a widened difference): LLVM vectorises it as byte
    arithmetic, 2.6x faster here."""
    N, D = train8.shape
    for i in range(N):
        row = train8[i]
        acc = np.uint32(0)
        for k in range(D):
            a = row[k]
            b = q8[k]
            acc += np.uint32(max(a, b) - min(a, b))
        out[i] = acc


@njit(cache=True, nogil=True)
def _sad_row(row, q8):
    acc = np.uint32(0)
    for k in range(row.shape[0]):
        a = row[k]
        b = q8[k]
        acc += np.uint32(max(a, b) - min(a, b))
    return acc


@njit(cache=True, nogil=True, fastmath=_REASSOC)
def _l1_row(row, query):
    """L1 distance of two rows, accumulated in float64 (summed in any order: vectorised)."""
    acc = 0.0
    for k in range(row.shape[0]):
        acc += abs(np.float64(row[k]) - np.float64(query[k]))
    return acc


@njit(cache=True, nogil=True)
def _nearest_l1_quantized(train, t8, err, scale, query, q8, q_err):
    """Exact L1 1-NN, pruned by a uint8 copy of the training rows.

    ``t8 = rint(train / scale)`` and ``err[i] = sum_k |train[i, k] - scale * t8[i, k]|`` (likewise
    ``q8``, ``q_err`` for the query). Per coordinate
    ``| |q - t| - scale |q8 - t8| | <= |q - scale q8| + |t - scale t8|``, so
    ``scale * SAD(q8, t8[i]) - q_err - err[i]`` is a lower bound of row ``i``'s L1 distance. One
    pass over the uint8 rows (a quarter of the float rows' memory) gives every bound; the row with
    the smallest gives a first best; the float distance is computed only for rows whose bound is
    below the best so far. Returns ``(index, distance)`` as :func:`_nearest_l1` (ties: the first).
    """
    N = train.shape[0]
    sad = np.empty(N, np.uint32)
    _sad_u8(t8, q8, sad)
    lb = np.empty(N)
    first = 0
    for i in range(N):
        lb[i] = scale * sad[i] - q_err - err[i]
        if lb[i] < lb[first]:
            first = i
    best_i = first
    best = _l1_row(train[first], query)
    for i in range(N):
        if i == first or lb[i] > best:
            continue
        d = _l1_row(train[i], query)
        if d < best or (d == best and i < best_i):
            best = d
            best_i = i
    return best_i, best
