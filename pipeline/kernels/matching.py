"""numba kernels of the MI/CC window matching (see :mod:`pipeline.matching` for the method).

Everything that depends on one point only is computed once per point: the quantised window and
its marginal entropy (MI), the zero-mean unit-norm window (CC). The pair loops then do only the
joint histogram (MI) or one dot product (CC). Inputs are checked by the wrappers in
:mod:`pipeline.matching`; the kernels trust them (C-contiguous, documented dtypes, windows inside
the image).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: marks a pair outside the radius gate (never a candidate)
EXCLUDED = -np.inf


@njit(cache=True, nogil=True)
def _xlogx_table(n):
    """``t[c] = c log c`` for ``c = 0..n`` (float64, ``t[0] = 0``)."""
    t = np.zeros(n + 1, dtype=np.float64)
    for c in range(2, n + 1):
        t[c] = c * math.log(c)
    return t


@njit(cache=True, nogil=True)
def _quantize_windows(image, pts, half, bins, q_out, h_out):
    """Per-window min-max quantisation and the marginal entropy of each window.

    image (H, W) uint8; pts (N, 2) int64 [u, v] with the window inside the image; q_out
    (N, (2 half + 1)^2) uint8 gets ``(g - min) * bins // (max - min + 1)`` row by row; h_out
    (N,) float64 gets the entropy (nats) of those labels. A flat window is all label 0, H = 0.
    """
    n = pts.shape[0]
    side = 2 * half + 1
    m = side * side
    table = _xlogx_table(m)
    counts = np.zeros(bins, dtype=np.int64)
    for i in range(n):
        u0 = pts[i, 0] - half
        v0 = pts[i, 1] - half
        mn = 255
        mx = 0
        for dv in range(side):
            for du in range(side):
                g = image[v0 + dv, u0 + du]
                if g < mn:
                    mn = g
                if g > mx:
                    mx = g
        span = np.int64(mx) - np.int64(mn) + 1
        counts[:] = 0
        k = 0
        for dv in range(side):
            for du in range(side):
                q = (np.int64(image[v0 + dv, u0 + du]) - mn) * bins // span
                q_out[i, k] = q
                counts[q] += 1
                k += 1
        s = 0.0
        for b in range(bins):
            s += table[counts[b]]
        h_out[i] = math.log(m) - s / m


@njit(cache=True, nogil=True)
def _normalize_windows(image, pts, half, w_out):
    """Zero-mean, unit-norm windows: w_out (N, side^2) float64; a flat window is all zeros
    (its CC with anything is 0)."""
    n = pts.shape[0]
    side = 2 * half + 1
    m = side * side
    for i in range(n):
        u0 = pts[i, 0] - half
        v0 = pts[i, 1] - half
        s = 0.0
        k = 0
        for dv in range(side):
            for du in range(side):
                g = float(image[v0 + dv, u0 + du])
                w_out[i, k] = g
                s += g
                k += 1
        mean = s / m
        ss = 0.0
        for k in range(m):
            w_out[i, k] -= mean
            ss += w_out[i, k] * w_out[i, k]
        if ss > 0.0:
            inv = 1.0 / math.sqrt(ss)
            for k in range(m):
                w_out[i, k] *= inv
        else:
            for k in range(m):
                w_out[i, k] = 0.0


@njit(cache=True, nogil=True, parallel=True)
def _mi_scores(q1, h1, q2, h2, bins, ref1, p2, radius2, sim):
    """Mutual information of every pair of windows, nats.

    q1 (N1, M) / q2 (N2, M) uint8 labels, h1 / h2 their marginal entropies; ref1 (N1, 2) and
    p2 (N2, 2) float64 positions, a pair farther apart than sqrt(radius2) gets EXCLUDED
    (radius2 = inf: no gate); sim (N1, N2) float64 out.
    ``MI = H1 + H2 - H12`` with ``H12 = log M - sum(c log c) / M`` over the joint counts, the
    sum built as the counts grow (so only the M touched cells are visited, never bins^2).
    """
    n1 = q1.shape[0]
    n2 = q2.shape[0]
    m = q1.shape[1]
    table = _xlogx_table(m)
    log_m = math.log(m)
    for i in prange(n1):
        hist = np.zeros(bins * bins, dtype=np.int32)
        ui = ref1[i, 0]
        vi = ref1[i, 1]
        for j in range(n2):
            du = p2[j, 0] - ui
            dv = p2[j, 1] - vi
            if du * du + dv * dv > radius2:
                sim[i, j] = EXCLUDED
                continue
            s = 0.0
            for k in range(m):
                idx = np.int64(q1[i, k]) * bins + np.int64(q2[j, k])
                c = hist[idx]
                s += table[c + 1] - table[c]
                hist[idx] = c + 1
            for k in range(m):
                hist[np.int64(q1[i, k]) * bins + np.int64(q2[j, k])] = 0
            sim[i, j] = h1[i] + h2[j] - (log_m - s / m)


@njit(cache=True, nogil=True, parallel=True)
def _cc_scores(w1, w2, ref1, p2, radius2, sim):
    """Correlation coefficient of every pair of zero-mean unit-norm windows (a dot product);
    the radius gate as :func:`_mi_scores`."""
    n1 = w1.shape[0]
    n2 = w2.shape[0]
    m = w1.shape[1]
    for i in prange(n1):
        ui = ref1[i, 0]
        vi = ref1[i, 1]
        for j in range(n2):
            du = p2[j, 0] - ui
            dv = p2[j, 1] - vi
            if du * du + dv * dv > radius2:
                sim[i, j] = EXCLUDED
                continue
            s = 0.0
            for k in range(m):
                s += w1[i, k] * w2[j, k]
            sim[i, j] = s
    return sim


@njit(cache=True, nogil=True)
def _criterion(sim, ref1, p2, proximity, d_min, crit):
    """The matching criterion: ``sim / sqrt(max(d, d_min))`` with proximity, else ``sim``;
    EXCLUDED pairs stay EXCLUDED. d is the pixel distance from ref1[i] to p2[j]."""
    n1, n2 = sim.shape
    for i in range(n1):
        for j in range(n2):
            s = sim[i, j]
            if not proximity or s == EXCLUDED:
                crit[i, j] = s
                continue
            du = p2[j, 0] - ref1[i, 0]
            dv = p2[j, 1] - ref1[i, 1]
            d = math.sqrt(du * du + dv * dv)
            if d < d_min:
                d = d_min
            crit[i, j] = s / math.sqrt(d)


@njit(cache=True, nogil=True)
def _match(sim, crit, threshold, second_chance, confidence_gate, pairs, scores, crits, second):
    """Mutual-best matching with the second chance; returns the number of pairs M written.

    For each i: j = argmax_j crit[i, j] (first of ties), r the runner-up. Nothing if
    sim[i, j] < threshold. If argmax_i' crit[i', j] == i: pair (i, j). Otherwise (the reverse
    check failed), with second_chance, if the
    confidence ``(crit[i, j] - crit[i, r]) / crit[i, j]`` (0 when crit[i, j] <= 0) is below
    confidence_gate, sim[i, r] >= threshold and argmax_i' crit[i', r] == i: pair (i, r),
    second[m] = True. pairs (N1, 2) int64, scores / crits (N1,) float64, second (N1,) bool out.
    """
    n1, n2 = crit.shape
    col_best = np.full(n2, -1, dtype=np.int64)
    col_val = np.full(n2, -np.inf)
    for i in range(n1):
        for j in range(n2):
            c = crit[i, j]
            if c > col_val[j]:
                col_val[j] = c
                col_best[j] = i
    m = 0
    for i in range(n1):
        best = -1
        runner = -1
        bv = -np.inf
        rv = -np.inf
        for j in range(n2):
            c = crit[i, j]
            if c > bv:
                runner = best
                rv = bv
                best = j
                bv = c
            elif c > rv:
                runner = j
                rv = c
        if best < 0:
            continue
        if sim[i, best] < threshold:
            continue  # no candidate at all: the second chance is for a failed reverse check
        if col_best[best] == i:
            pairs[m, 0] = i
            pairs[m, 1] = best
            scores[m] = sim[i, best]
            crits[m] = bv
            second[m] = False
            m += 1
            continue
        if not second_chance or runner < 0:
            continue
        confidence = (bv - rv) / bv if bv > 0.0 else 0.0
        if confidence < confidence_gate and sim[i, runner] >= threshold:
            if col_best[runner] == i:
                pairs[m, 0] = i
                pairs[m, 1] = runner
                scores[m] = sim[i, runner]
                crits[m] = rv
                second[m] = True
                m += 1
    return m
