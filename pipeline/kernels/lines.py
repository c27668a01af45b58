"""numba kernels of the line extraction (:mod:`pipeline.lines`): great-circle RANSAC on bearings.

Randomness is a seeded state array (MINSTD, ``x <- 48271 x mod 2^31 - 1``): the same seed gives
the same lines with and without the JIT (``NUMBA_DISABLE_JIT=1``), and products stay below 2^47
so nothing overflows in int64.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_MINSTD_A = 48271
_MINSTD_M = 2147483647
#: log(1 - 0.99): RANSAC stops when a better line would have been sampled with 99 % probability
_LOG_MISS = math.log(0.01)


@njit(cache=True, nogil=True)
def _rand_below(state, k):
    """A pseudo-random integer in ``[0, k)``; advances ``state[0]`` (int64, in 1..2^31-2)."""
    state[0] = (state[0] * _MINSTD_A) % _MINSTD_M
    return state[0] % k


@njit(cache=True, nogil=True)
def _sym3_smallest(M, out):
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 ``M`` (cyclic Jacobi;
    numba's ``eigh`` would need scipy's LAPACK). ``M`` is overwritten."""
    V = np.eye(3)
    for _ in range(12):
        off = abs(M[0, 1]) + abs(M[0, 2]) + abs(M[1, 2])
        if off < 1e-300:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                if M[p, q] == 0.0:
                    continue
                theta = (M[q, q] - M[p, p]) / (2.0 * M[p, q])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):  # M <- M J (columns p, q)
                    mkp, mkq = M[k, p], M[k, q]
                    M[k, p] = c * mkp - s * mkq
                    M[k, q] = s * mkp + c * mkq
                for k in range(3):  # M <- J^T M (rows p, q)
                    mpk, mqk = M[p, k], M[q, k]
                    M[p, k] = c * mpk - s * mqk
                    M[q, k] = s * mpk + c * mqk
                for k in range(3):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    k = 0
    for j in range(1, 3):
        if M[j, j] < M[k, k]:
            k = j
    ln = math.sqrt(V[0, k] ** 2 + V[1, k] ** 2 + V[2, k] ** 2)
    for a in range(3):
        out[a] = V[a, k] / ln


@njit(cache=True, nogil=True)
def _smallest_eigvec(bear, idx, m, out):
    """Unit vector minimising sum (n . s)^2 over ``bear[idx[:m]]`` (total least squares normal)."""
    M = np.zeros((3, 3))
    for q in range(m):
        s = bear[idx[q]]
        for a in range(3):
            for b in range(3):
                M[a, b] += s[a] * s[b]
    _sym3_smallest(M, out)


@njit(cache=True, nogil=True)
def _count_inliers(bear, eps, act, n_act, n0, n1, n2, inl):
    """Write the active points with ``|n . s| < eps`` into ``inl``; returns their count."""
    c = 0
    for q in range(n_act):
        i = act[q]
        d = n0 * bear[i, 0] + n1 * bear[i, 1] + n2 * bear[i, 2]
        if abs(d) < eps[i]:
            inl[c] = i
            c += 1
    return c


@njit(cache=True, nogil=True)
def _largest_run(bear, pix_ang, inl, m, normal, gap_px, run, t_out):
    """The largest run of ``inl[:m]`` along the great circle of ``normal``.

    Points are ordered by their angle ``t`` about ``normal``; a run ends where two neighbours are
    more than ``gap_px`` pixel angles apart (the circle wraps around). The run's point indices go
    to ``run`` (in order along the circle) and their angles from the run's first point to
    ``t_out``; returns the run's length.
    """
    # an orthonormal basis (e1, e2) of the circle's plane
    n0, n1, n2 = normal[0], normal[1], normal[2]
    if abs(n0) < 0.9:
        a0, a1, a2 = 1.0, 0.0, 0.0
    else:
        a0, a1, a2 = 0.0, 1.0, 0.0
    d = a0 * n0 + a1 * n1 + a2 * n2
    e10, e11, e12 = a0 - d * n0, a1 - d * n1, a2 - d * n2
    ln = math.sqrt(e10 * e10 + e11 * e11 + e12 * e12)
    e10, e11, e12 = e10 / ln, e11 / ln, e12 / ln
    e20 = n1 * e12 - n2 * e11
    e21 = n2 * e10 - n0 * e12
    e22 = n0 * e11 - n1 * e10
    t = np.empty(m)
    for q in range(m):
        s = bear[inl[q]]
        t[q] = math.atan2(
            s[0] * e20 + s[1] * e21 + s[2] * e22, s[0] * e10 + s[1] * e11 + s[2] * e12
        )
    order = np.argsort(t)
    # start after the largest gap so that a run never straddles the start
    big, start = -1.0, 0
    for q in range(m):
        a = order[q]
        b = order[(q + 1) % m]
        g = t[b] - t[a]
        if q == m - 1:
            g += 2.0 * math.pi
        if g > big:
            big, start = g, (q + 1) % m
    best_len, best_start = 0, 0
    cur_start, cur_len = 0, 0
    for r in range(m):
        q = (start + r) % m
        if cur_len == 0:
            cur_start, cur_len = r, 1
        else:
            prev = order[(start + r - 1) % m]
            g = t[order[q]] - t[prev]
            if g < 0.0:
                g += 2.0 * math.pi
            lim = gap_px * max(pix_ang[inl[prev]], pix_ang[inl[order[q]]])
            if g > lim:
                if cur_len > best_len:
                    best_len, best_start = cur_len, cur_start
                cur_start, cur_len = r, 1
            else:
                cur_len += 1
    if cur_len > best_len:
        best_len, best_start = cur_len, cur_start
    t0 = t[order[(start + best_start) % m]]
    for r in range(best_len):
        q = order[(start + best_start + r) % m]
        run[r] = inl[q]
        # the angle from the run's first point, in [0, 2 pi): increasing along the run even
        # where it crosses the +-pi cut
        t_out[r] = (t[q] - t0) % (2.0 * math.pi)
    return best_len


@njit(cache=True, nogil=True)
def _extract_lines(
    bear,
    pix_ang,
    comp_off,
    inlier_px,
    min_sample_px,
    gap_px,
    iterations,
    score_sample,
    pair_window,
    min_pixels,
    max_failures,
    seed,
    normals_out,
    line_of,
    t_along,
):
    """Great-circle RANSAC on every boundary; returns the number of lines (-1: out full).

    Parameters
    ----------
    bear : (P, 3) float64
        Unit bearings of the edge pixels, grouped by boundary.
    pix_ang : (P,) float64
        Angular size of each pixel, rad.
    comp_off : (C + 1,) int64
        Boundary ``c`` holds points ``comp_off[c]:comp_off[c + 1]``.
    inlier_px, min_sample_px, gap_px : float
        Inlier distance, minimum distance of the two sample points, largest gap within a line,
        all in pixels (converted to angles per point with ``pix_ang``).
    iterations, score_sample, pair_window, min_pixels, max_failures, seed : int
        Most samples per fit; most points a hypothesis is scored on; the second sample point is
        at most this many places from the first in the boundary's trace order; smallest line;
        failed fits before a boundary is given up; RNG seed.
    normals_out : (L_max, 3) float64
        Receives the unit normals.
    line_of : (P,) int64
        Receives each point's line (-1: none).
    t_along : (P,) float64
        Receives each line point's angle along its circle, rad.
    """
    P = bear.shape[0]
    eps = np.empty(P)
    for i in range(P):
        eps[i] = inlier_px * pix_ang[i]
        line_of[i] = -1
    state = np.empty(1, np.int64)
    state[0] = 1 + (seed % (_MINSTD_M - 1))
    n_lines = 0
    max_comp = 0
    for c in range(comp_off.shape[0] - 1):
        max_comp = max(max_comp, comp_off[c + 1] - comp_off[c])
    act = np.empty(max_comp, np.int64)
    inl = np.empty(max_comp, np.int64)
    best_inl = np.empty(max_comp, np.int64)
    run = np.empty(max_comp, np.int64)
    sub = np.empty(max_comp, np.int64)
    t_run = np.empty(max_comp)
    nrm = np.empty(3)
    for c in range(comp_off.shape[0] - 1):
        a0, a1 = comp_off[c], comp_off[c + 1]
        n_act = 0
        for i in range(a0, a1):
            act[n_act] = i
            n_act += 1
        failures = 0
        while n_act >= min_pixels and failures < max_failures:
            # hypotheses are scored on an evenly spread subset of at most score_sample points
            # (the winner's inliers are then taken on all points); RANSAC stops early once
            # ``iterations`` is more than enough for the best support so far (99 % confidence)
            step = max(1, n_act // score_sample)
            first = _rand_below(state, step)
            n_sub = 0
            for q in range(first, n_act, step):
                sub[n_sub] = act[q]
                n_sub += 1
            best = 0
            need = iterations
            it = 0
            while it < need:
                it += 1
                # the second point is drawn near the first in the boundary's trace order:
                # pixels of one line are neighbours there far more often than a random pair
                qi = _rand_below(state, n_act)
                lo = max(0, qi - pair_window)
                hi = min(n_act, qi + pair_window + 1)
                i = act[qi]
                j = act[lo + _rand_below(state, hi - lo)]
                si, sj = bear[i], bear[j]
                n0 = si[1] * sj[2] - si[2] * sj[1]
                n1 = si[2] * sj[0] - si[0] * sj[2]
                n2 = si[0] * sj[1] - si[1] * sj[0]
                ln = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
                if ln < min_sample_px * max(pix_ang[i], pix_ang[j]):
                    continue
                n0, n1, n2 = n0 / ln, n1 / ln, n2 / ln
                cnt = _count_inliers(bear, eps, sub, n_sub, n0, n1, n2, inl)
                if cnt > best:
                    best = cnt
                    nrm[0], nrm[1], nrm[2] = n0, n1, n2
                    frac = cnt / n_sub
                    if frac >= 0.999:
                        need = min(need, it)
                    else:
                        need = min(
                            iterations, int(math.ceil(_LOG_MISS / math.log(1.0 - frac * frac)))
                        )
            best = _count_inliers(bear, eps, act, n_act, nrm[0], nrm[1], nrm[2], best_inl)
            if best < min_pixels:
                failures += 1
                continue
            # refine on the inliers, take the inliers again, keep one unbroken run of them
            _smallest_eigvec(bear, best_inl, best, nrm)
            m = _count_inliers(bear, eps, act, n_act, nrm[0], nrm[1], nrm[2], inl)
            if m < min_pixels:
                failures += 1
                continue
            m = _largest_run(bear, pix_ang, inl, m, nrm, gap_px, run, t_run)
            if m < min_pixels:
                failures += 1
                continue
            _smallest_eigvec(bear, run, m, nrm)
            if n_lines >= normals_out.shape[0]:
                return -1
            normals_out[n_lines, 0] = nrm[0]
            normals_out[n_lines, 1] = nrm[1]
            normals_out[n_lines, 2] = nrm[2]
            for q in range(m):
                line_of[run[q]] = n_lines
                t_along[run[q]] = t_run[q]
            n_lines += 1
            # drop the line's points from the active set
            k = 0
            for q in range(n_act):
                if line_of[act[q]] < 0:
                    act[k] = act[q]
                    k += 1
            n_act = k
    return n_lines


@njit(cache=True, nogil=True)
def _trace_boundaries(edges, min_pixels, order_out, comp_off_out):
    """Boundaries: 8-connected edge pixels, each traced depth-first from its first pixel in
    raster order (so that consecutive points mostly follow the edge); boundaries with fewer than
    ``min_pixels`` pixels are dropped.

    Parameters
    ----------
    edges : (H, W) uint8
        Non-zero on edge pixels (not modified).
    order_out : (P_max,) int64
        Receives the flat pixel indices ``v * W + u``, boundary after boundary.
    comp_off_out : (C_max + 1,) int64
        Receives the boundaries' offsets into ``order_out``.

    Returns
    -------
    (n_points, n_boundaries)
    """
    H, W = edges.shape
    todo = edges.copy()
    stack = np.empty(order_out.shape[0] + 8, np.int64)
    n = 0
    n_b = 0
    comp_off_out[0] = 0
    for v0 in range(H):
        for u0 in range(W):
            if todo[v0, u0] == 0:
                continue
            start = n
            top = 0
            stack[top] = v0 * W + u0
            top += 1
            todo[v0, u0] = 0
            while top > 0:
                top -= 1
                p = stack[top]
                order_out[n] = p
                n += 1
                v = p // W
                u = p - v * W
                for dv in range(-1, 2):
                    vv = v + dv
                    if vv < 0 or vv >= H:
                        continue
                    for du in range(-1, 2):
                        uu = u + du
                        if uu < 0 or uu >= W or todo[vv, uu] == 0:
                            continue
                        todo[vv, uu] = 0
                        stack[top] = vv * W + uu
                        top += 1
            if n - start < min_pixels:
                n = start
            else:
                n_b += 1
                comp_off_out[n_b] = n
    return n, n_b


@njit(cache=True, nogil=True)
def _lines_order(line_of, t_along, n_lines, order_out, offsets_out):
    """Points of each line, ordered by line then by their angle along it.

    Parameters
    ----------
    line_of : (P,) int64
        Line of each point (-1: none).
    t_along : (P,) float64
        Angle of each point along its line.
    order_out : (P,) int64
        Receives the point indices (the first ``offsets_out[-1]`` are set).
    offsets_out : (n_lines + 1,) int64
        Receives the lines' offsets.
    """
    counts = np.zeros(n_lines, np.int64)
    for i in range(line_of.shape[0]):
        if line_of[i] >= 0:
            counts[line_of[i]] += 1
    offsets_out[0] = 0
    for k in range(n_lines):
        offsets_out[k + 1] = offsets_out[k] + counts[k]
    fill = offsets_out[:-1].copy()
    for i in range(line_of.shape[0]):
        k = line_of[i]
        if k >= 0:
            order_out[fill[k]] = i
            fill[k] += 1
    for k in range(n_lines):
        a, b = offsets_out[k], offsets_out[k + 1]
        seg = order_out[a:b].copy()
        o = np.argsort(t_along[seg])
        for q in range(b - a):
            order_out[a + q] = seg[o[q]]


@njit(cache=True, nogil=True)
def _gather_rows(flat, bearings, pixel_angle, bear_out, ang_out):
    """``bear_out[i] = bearings[flat[i]]``, ``ang_out[i] = pixel_angle[flat[i]]`` (flat tables:
    (H * W, 3) and (H * W,))."""
    for i in range(flat.shape[0]):
        p = flat[i]
        bear_out[i, 0] = bearings[p, 0]
        bear_out[i, 1] = bearings[p, 1]
        bear_out[i, 2] = bearings[p, 2]
        ang_out[i] = pixel_angle[p]


@njit(cache=True, nogil=True)
def _assemble(sel, flat, bear, t_along, width, pixels_out, bear_out, t_out):
    """The line points in line order: pixels ``[u, v]``, bearings and angles of ``sel``."""
    for i in range(sel.shape[0]):
        k = sel[i]
        p = flat[k]
        v = p // width
        pixels_out[i, 0] = p - v * width
        pixels_out[i, 1] = v
        bear_out[i, 0] = bear[k, 0]
        bear_out[i, 1] = bear[k, 1]
        bear_out[i, 2] = bear[k, 2]
        t_out[i] = t_along[k]
