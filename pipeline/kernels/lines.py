"""numba kernels of the line extraction (:mod:`pipeline.lines`): edge chains, split-and-merge
and total-least-squares great circles on bearings.

Deterministic: the same edges give the same lines (no random draws), with and without the JIT
(``NUMBA_DISABLE_JIT=1``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _sym3_smallest(M, out):
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 ``M`` (cyclic Jacobi;
    numba's ``eigh`` would need scipy's LAPACK). ``M`` is overwritten. The sweeps stop once the
    off-diagonal is at the rounding of the diagonal (1e-15 of its size: the vector is then
    exact to that over the eigenvalues' gap), at most 12."""
    V = np.eye(3)
    size = abs(M[0, 0]) + abs(M[1, 1]) + abs(M[2, 2])
    for _ in range(12):
        off = abs(M[0, 1]) + abs(M[0, 2]) + abs(M[1, 2])
        if off <= 1e-15 * size or off < 1e-300:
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
def _scatter_prefix(bear, pre):
    """``pre[i]``: the sums of ``s s^T`` (its 6 distinct entries: xx, xy, xz, yy, yz, zz) of
    the points before ``i``; points ``lo..hi`` sum to ``pre[hi + 1] - pre[lo]``."""
    for a in range(6):
        pre[0, a] = 0.0
    for i in range(bear.shape[0]):
        x, y, z = bear[i, 0], bear[i, 1], bear[i, 2]
        pre[i + 1, 0] = pre[i, 0] + x * x
        pre[i + 1, 1] = pre[i, 1] + x * y
        pre[i + 1, 2] = pre[i, 2] + x * z
        pre[i + 1, 3] = pre[i, 3] + y * y
        pre[i + 1, 4] = pre[i, 4] + y * z
        pre[i + 1, 5] = pre[i, 5] + z * z


@njit(cache=True, nogil=True)
def _tls_fits(bear, eps, pre, lo, hi, M, nrm):
    """The TLS normal of points ``lo..hi`` (inclusive; their scatter from the prefix sums
    ``pre``, :func:`_scatter_prefix`) into ``nrm``; whether every one of them is within its
    inlier distance ``eps`` of that circle. ``M`` (3, 3) is scratch."""
    M[0, 0] = pre[hi + 1, 0] - pre[lo, 0]
    M[0, 1] = M[1, 0] = pre[hi + 1, 1] - pre[lo, 1]
    M[0, 2] = M[2, 0] = pre[hi + 1, 2] - pre[lo, 2]
    M[1, 1] = pre[hi + 1, 3] - pre[lo, 3]
    M[1, 2] = M[2, 1] = pre[hi + 1, 4] - pre[lo, 4]
    M[2, 2] = pre[hi + 1, 5] - pre[lo, 5]
    _sym3_smallest(M, nrm)
    for i in range(lo, hi + 1):
        if abs(nrm[0] * bear[i, 0] + nrm[1] * bear[i, 1] + nrm[2] * bear[i, 2]) >= eps[i]:
            return False
    return True


@njit(cache=True, nogil=True)
def _split_merge(bear, pix_ang, eps, pre, a0, a1, min_sample_px, lo_out, hi_out, stack, M, nrm):
    """Split-and-merge of the boundary ``a0:a1`` in its trace order; returns the pieces' count.

    Split (Douglas-Peucker on the sphere, as Bazin et al. 2007's catadioptric split-and-merge):
    a range whose every point is within its inlier distance ``eps`` of the great circle through
    its two ends is a piece; else it is split at the point farthest from that circle (ends
    closer than ``min_sample_px`` pixel angles span no circle: split at the point farthest
    from the first end). Merge (Pavlidis and Horowitz): neighbouring pieces whose joint TLS
    circle holds all their points within ``eps`` become one, left to right. Piece ``k`` is
    points ``lo_out[k]..hi_out[k]`` (inclusive; neighbours share their split point).
    """
    n_p = 0
    top = 0
    stack[0, 0] = a0
    stack[0, 1] = a1 - 1
    top = 1
    while top > 0:
        top -= 1
        lo = stack[top, 0]
        hi = stack[top, 1]
        if hi - lo < 2:
            lo_out[n_p] = lo
            hi_out[n_p] = hi
            n_p += 1
            continue
        si, sj = bear[lo], bear[hi]
        n0 = si[1] * sj[2] - si[2] * sj[1]
        n1 = si[2] * sj[0] - si[0] * sj[2]
        n2 = si[0] * sj[1] - si[1] * sj[0]
        ln = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        worst = -1
        far = -1.0
        if ln >= min_sample_px * max(pix_ang[lo], pix_ang[hi]):
            n0, n1, n2 = n0 / ln, n1 / ln, n2 / ln
            inside = True
            for q in range(lo + 1, hi):
                d = abs(n0 * bear[q, 0] + n1 * bear[q, 1] + n2 * bear[q, 2])
                if d >= eps[q]:
                    inside = False
                if d > far:
                    far, worst = d, q
            if inside:
                lo_out[n_p] = lo
                hi_out[n_p] = hi
                n_p += 1
                continue
        else:
            for q in range(lo + 1, hi):
                d = 1.0 - (si[0] * bear[q, 0] + si[1] * bear[q, 1] + si[2] * bear[q, 2])
                if d > far:
                    far, worst = d, q
        # the left part on top: pieces come out in trace order
        stack[top, 0] = worst
        stack[top, 1] = hi
        stack[top + 1, 0] = lo
        stack[top + 1, 1] = worst
        top += 2
    # merge, left to right
    k = 0
    for q in range(1, n_p):
        if _tls_fits(bear, eps, pre, lo_out[k], hi_out[q], M, nrm):
            hi_out[k] = hi_out[q]
        else:
            k += 1
            lo_out[k] = lo_out[q]
            hi_out[k] = hi_out[q]
    return k + 1 if n_p > 0 else 0


@njit(cache=True, nogil=True)
def _extract_lines(
    bear,
    pix_ang,
    comp_off,
    chain_off,
    inlier_px,
    min_sample_px,
    gap_px,
    min_pixels,
    normals_out,
    line_of,
    t_along,
):
    """Great circles of every boundary, hypothesised by split-and-merge; returns the number of
    lines (-1: out full).

    Each boundary's chains (:func:`_chain_order`) are cut into pieces by :func:`_split_merge`;
    the pieces of at least ``min_pixels`` points (a straight run of the edge as long as the
    smallest line) are the hypotheses, the longest first (ties in trace order). A hypothesis
    is the TLS circle of its points not yet on a line; its
    inliers are taken on all the boundary's points not yet on a line (the pieces of one line
    on several chains, or beyond a junction, join it), the circle refined on them by TLS, the
    inliers taken again, and their largest run without a gap of more than ``gap_px`` pixel
    angles (:func:`_largest_run`) is the line, re-fitted by TLS, if it has at least
    ``min_pixels`` points; they leave the boundary. No random draws: the same edges give the
    same lines.

    Parameters
    ----------
    bear : (P, 3) float64
        Unit bearings of the edge pixels, grouped by boundary, chain after chain.
    pix_ang : (P,) float64
        Angular size of each pixel, rad.
    comp_off : (C + 1,) int64
        Boundary ``c`` holds points ``comp_off[c]:comp_off[c + 1]``.
    chain_off : (K + 1,) int64
        Chain ``k`` holds points ``chain_off[k]:chain_off[k + 1]``, in order along the edge
        (each within one boundary).
    inlier_px, min_sample_px, gap_px : float
        Inlier distance, the shortest chord a circle is drawn through, largest gap within a
        line, all in pixels (turned into angles per point with ``pix_ang``).
    min_pixels : int
        Smallest line, points.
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
    n_lines = 0
    max_comp = 0
    for c in range(comp_off.shape[0] - 1):
        max_comp = max(max_comp, comp_off[c + 1] - comp_off[c])
    act = np.empty(max_comp, np.int64)
    inl = np.empty(max_comp, np.int64)
    run = np.empty(max_comp, np.int64)
    t_run = np.empty(max_comp)
    lo_p = np.empty(max_comp + 1, np.int64)
    hi_p = np.empty(max_comp + 1, np.int64)
    size_p = np.empty(max_comp + 1, np.int64)
    stack = np.empty((max_comp + 2, 2), np.int64)
    nrm = np.empty(3)
    M = np.empty((3, 3))
    pre = np.empty((P + 1, 6))
    _scatter_prefix(bear, pre)
    ch = 0
    for c in range(comp_off.shape[0] - 1):
        a0, a1 = comp_off[c], comp_off[c + 1]
        n_p = 0
        while ch < chain_off.shape[0] - 1 and chain_off[ch + 1] <= a1:
            n_p += _split_merge(
                bear,
                pix_ang,
                eps,
                pre,
                chain_off[ch],
                chain_off[ch + 1],
                min_sample_px,
                lo_p[n_p:],
                hi_p[n_p:],
                stack,
                M,
                nrm,
            )
            ch += 1
        for k in range(n_p):
            size_p[k] = hi_p[k] - lo_p[k] + 1
        order = np.argsort(-size_p[:n_p], kind="mergesort")
        n_act = a1 - a0
        for i in range(a0, a1):
            act[i - a0] = i
        for r in range(n_p):
            k = order[r]
            if n_act < min_pixels or size_p[k] < min_pixels:
                break
            # the piece's points not yet on a line: its TLS circle is the hypothesis
            m = 0
            for i in range(lo_p[k], hi_p[k] + 1):
                if line_of[i] < 0:
                    inl[m] = i
                    m += 1
            if m < min_pixels:
                continue
            _smallest_eigvec(bear, inl, m, nrm)
            m = _count_inliers(bear, eps, act, n_act, nrm[0], nrm[1], nrm[2], inl)
            if m < min_pixels:
                continue
            _smallest_eigvec(bear, inl, m, nrm)
            m = _count_inliers(bear, eps, act, n_act, nrm[0], nrm[1], nrm[2], inl)
            if m < min_pixels:
                continue
            m = _largest_run(bear, pix_ang, inl, m, nrm, gap_px, run, t_run)
            if m < min_pixels:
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
            kk = 0
            for q in range(n_act):
                if line_of[act[q]] < 0:
                    act[kk] = act[q]
                    kk += 1
            n_act = kk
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


#: the 8 neighbours, the 4-connected first (a walk that takes a diagonal step past a pixel
#: 4-connected to both would leave that pixel out of the chain)
_NB_DV = np.array([0, 1, 0, -1, 1, 1, -1, -1], np.int64)
_NB_DU = np.array([1, 0, -1, 0, 1, -1, 1, -1], np.int64)


@njit(cache=True, nogil=True)
def _chain_order(flat, comp_off, H, W, order_out, chain_off_out):
    """Each boundary's pixels as chains (edge linking): a chain starts at a pixel of the
    boundary with one neighbour in it (an end; then at any pixel left: a closed outline) and
    walks to a neighbour not yet visited (4-connected first) until there is none. Writes into
    ``order_out`` the positions in ``flat`` of the boundaries' points, chain after chain (each
    boundary's within its own ``comp_off`` span) and into ``chain_off_out`` the chains' offsets;
    returns the number of chains."""
    lab = np.full(H * W, -1, np.int32)
    for i in range(flat.shape[0]):
        lab[flat[i]] = i
    seen = np.zeros(flat.shape[0], np.bool_)
    n_ch = 0
    chain_off_out[0] = 0
    n = 0
    for c in range(comp_off.shape[0] - 1):
        a0, a1 = comp_off[c], comp_off[c + 1]
        for pass_ in range(2):
            for i0 in range(a0, a1):
                if seen[i0]:
                    continue
                if pass_ == 0:  # ends first
                    p = flat[i0]
                    v, u = p // W, p % W
                    deg = 0
                    for k in range(8):
                        vv, uu = v + _NB_DV[k], u + _NB_DU[k]
                        if 0 <= vv < H and 0 <= uu < W and lab[vv * W + uu] >= 0:
                            deg += 1
                    if deg > 1:
                        continue
                i = i0
                while i >= 0:
                    seen[i] = True
                    order_out[n] = i
                    n += 1
                    p = flat[i]
                    v, u = p // W, p % W
                    nxt = -1
                    for k in range(8):
                        vv, uu = v + _NB_DV[k], u + _NB_DU[k]
                        if 0 <= vv < H and 0 <= uu < W:
                            j = lab[vv * W + uu]
                            if j >= 0 and not seen[j]:
                                nxt = j
                                break
                    i = nxt
                n_ch += 1
                chain_off_out[n_ch] = n
    return n_ch
