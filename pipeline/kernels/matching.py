"""numba kernels of the MI/CC window matching (see :mod:`pipeline.matching` for the method).

Everything that depends on one point only is computed once per point: the quantised window and
its marginal entropy (MI), the zero-mean unit-norm window (CC). The pair loops then do only the
joint histogram (MI) or one dot product (CC). Inputs are checked by the wrappers in
:mod:`pipeline.matching`; the kernels trust them (C-contiguous, documented dtypes, windows inside
the image).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange, types
from numba.extending import intrinsic

#: marks a pair outside the radius gate (never a candidate)
EXCLUDED = -np.inf
#: fastmath flags of the CC dot product: reassociation lets LLVM vectorise the sum (results
#: differ from the sequential sum by rounding only, ~1e-16)
DOT_FASTMATH = {"reassoc", "contract"}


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


def _popcount_py(x):
    """Set bits of a uint64 (the plain-Python twin of the LLVM intrinsic, for NUMBA_DISABLE_JIT)."""
    return int(x).bit_count()


if numba.config.DISABLE_JIT:
    _popcount = _popcount_py
else:

    @intrinsic
    def _popcount(typingctx, x):
        """Set bits of a uint64: LLVM ``ctpop`` (one POPCNT on x86-64, CNT + ADDV on aarch64)."""
        if not isinstance(x, types.Integer):
            return None
        sig = types.uint64(types.uint64)

        def codegen(context, builder, signature, args):
            return builder.ctpop(args[0])

        return sig, codegen


@njit(cache=True, nogil=True)
def _label_masks(labels, bins, masks, n_used):
    """Bit masks of the labels present in each window, packed first.

    labels (N, M) uint8 < bins; masks (N, bins, words) uint64 out: rows 0 .. n_used[i] - 1 of
    window i are the masks of its present labels in label order (bit k of word k // 64 set where
    sample k has that label), the other rows 0; n_used (N,) int64 out. The joint counts of MI need
    only these masks, not which label each is.
    """
    n, m = labels.shape
    words = masks.shape[2]
    scratch = np.zeros((bins, words), dtype=np.uint64)
    for i in range(n):
        scratch[:] = 0
        for k in range(m):
            scratch[labels[i, k], k // 64] |= np.uint64(1) << np.uint64(k % 64)
        masks[i] = 0
        c = 0
        for b in range(bins):
            present = False
            for w in range(words):
                if scratch[b, w] != 0:
                    present = True
            if present:
                for w in range(words):
                    masks[i, c, w] = scratch[b, w]
                c += 1
        n_used[i] = c


@njit(cache=True, nogil=True)
def _mi_row(i, m1, n1u, h1, m2, n2u, h2, table, ref1, p2, radius2, sim):
    """Row i of :func:`_mi_scores` (table: :func:`_xlogx_table` of the samples per window)."""
    n2 = m2.shape[0]
    words = m1.shape[2]
    n_samples = table.shape[0] - 1
    log_m = math.log(n_samples)
    ui = ref1[i, 0]
    vi = ref1[i, 1]
    for j in range(n2):
        du = p2[j, 0] - ui
        dv = p2[j, 1] - vi
        if du * du + dv * dv > radius2:
            sim[i, j] = EXCLUDED
            continue
        s = 0.0
        if words == 2:  # windows of 65..128 samples (9x9, 11x11): the common case, unrolled
            for a in range(n1u[i]):
                a0 = m1[i, a, 0]
                a1 = m1[i, a, 1]
                for b in range(n2u[j]):
                    s += table[_popcount(a0 & m2[j, b, 0]) + _popcount(a1 & m2[j, b, 1])]
        else:
            for a in range(n1u[i]):
                for b in range(n2u[j]):
                    c = 0
                    for w in range(words):
                        c += _popcount(m1[i, a, w] & m2[j, b, w])
                    s += table[c]
        sim[i, j] = h1[i] + h2[j] - (log_m - s / n_samples)


@njit(cache=True, nogil=True, parallel=True)
def _mi_scores(m1, n1u, h1, m2, n2u, h2, n_samples, ref1, p2, radius2, sim):
    """Mutual information of every pair of windows, nats (rows in parallel).

    m1 / m2, n1u / n2u: :func:`_label_masks` of the two frames; h1 / h2 the marginal
    entropies; n_samples the samples per window (81); ref1 (N1, 2) and p2 (N2, 2) float64
    positions, a pair farther apart than sqrt(radius2) gets EXCLUDED (radius2 = inf: no gate);
    sim (N1, N2) float64 out. ``MI = H1 + H2 - H12`` with ``H12 = log M - sum(c log c) / M``;
    each joint count is ``popcount(mask1[a] & mask2[b])`` over the present labels of the two
    windows, so a pair costs (labels1 x labels2 x words) AND + POPCNT and no memory traffic.
    """
    table = _xlogx_table(n_samples)
    for i in prange(m1.shape[0]):
        _mi_row(i, m1, n1u, h1, m2, n2u, h2, table, ref1, p2, radius2, sim)


@njit(cache=True, nogil=True)
def _mi_scores_serial(m1, n1u, h1, m2, n2u, h2, n_samples, ref1, p2, radius2, sim):
    """:func:`_mi_scores` on one thread (small or gated problems: no thread hand-off)."""
    table = _xlogx_table(n_samples)
    for i in range(m1.shape[0]):
        _mi_row(i, m1, n1u, h1, m2, n2u, h2, table, ref1, p2, radius2, sim)


@njit(cache=True, nogil=True, fastmath=DOT_FASTMATH)
def _cc_row(i, w1, w2, ref1, p2, radius2, sim):
    """Row i of :func:`_cc_scores`."""
    m = w1.shape[1]
    ui = ref1[i, 0]
    vi = ref1[i, 1]
    for j in range(w2.shape[0]):
        du = p2[j, 0] - ui
        dv = p2[j, 1] - vi
        if du * du + dv * dv > radius2:
            sim[i, j] = EXCLUDED
            continue
        s = 0.0
        for k in range(m):
            s += w1[i, k] * w2[j, k]
        sim[i, j] = s


@njit(cache=True, nogil=True, parallel=True)
def _cc_scores(w1, w2, ref1, p2, radius2, sim):
    """Correlation coefficient of every pair of zero-mean unit-norm windows (a dot product),
    rows in parallel; the radius gate as :func:`_mi_scores`."""
    for i in prange(w1.shape[0]):
        _cc_row(i, w1, w2, ref1, p2, radius2, sim)


@njit(cache=True, nogil=True)
def _cc_scores_serial(w1, w2, ref1, p2, radius2, sim):
    """:func:`_cc_scores` on one thread."""
    for i in range(w1.shape[0]):
        _cc_row(i, w1, w2, ref1, p2, radius2, sim)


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
def _gate_value(sim, h1, h2, normalize, i, j):
    """What the threshold is compared with: sim[i, j], or with normalize the normalised MI
    ``sim / sqrt(h1[i] h2[j])`` in [0, 1] (0 when a window is flat)."""
    if not normalize:
        return sim[i, j]
    den = math.sqrt(h1[i] * h2[j])
    return sim[i, j] / den if den > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _match(
    sim, crit, h1, h2, normalize, threshold, second_chance, confidence_gate, pairs, scores,
    crits, second,
):  # fmt: skip
    """Mutual-best matching with the second chance; returns the number of pairs M written.

    For each i: j = argmax_j crit[i, j] (first of ties), r the runner-up. Nothing if
    :func:`_gate_value` (sim[i, j], normalised by the entropies h1 / h2 with normalize) is below
    threshold. If argmax_i' crit[i', j] == i: pair (i, j). Otherwise (the reverse
    check failed), with second_chance, if the
    confidence ``(crit[i, j] - crit[i, r]) / crit[i, j]`` (0 when crit[i, j] <= 0) is below
    confidence_gate, r passes the threshold and argmax_i' crit[i', r] == i: pair (i, r),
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
        if _gate_value(sim, h1, h2, normalize, i, best) < threshold:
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
        if (
            confidence < confidence_gate
            and _gate_value(sim, h1, h2, normalize, i, runner) >= threshold
        ):
            if col_best[runner] == i:
                pairs[m, 0] = i
                pairs[m, 1] = runner
                scores[m] = sim[i, runner]
                crits[m] = rv
                second[m] = True
                m += 1
    return m
