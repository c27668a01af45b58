"""numba kernels of the layout (:mod:`pipeline.layout`, :mod:`pipeline.layout_shapes`): the
orientation-consistency scores of boxes and of the floor polygons beyond them.

One file for both, because numba caches a kernel per source file: a kernel compiled from a
function of another file keeps that function's old code in the cache when only the other file
changes (numba's documented limit; ``tests/unit/test_kernel_cache.py`` keeps every cached
kernel to the globals of its own file).

A box hypothesis is a wall offset per side, ``c`` (ceiling above the camera) and ``h`` (floor
below it). Each edge pixel's ray meets one surface of the box; the pixel is *consistent* when its
line's class can lie on that surface: a vertical line on a wall, a line along ``a`` on the floor,
the ceiling or a wall ``b = const``, a line along ``b`` on the floor, the ceiling or a wall
``a = const``. A ray whose horizontal direction is in quadrant (sign a, sign b) can only meet the
walls of those two sides, so the score of a box is the sum of four quadrant scores, each of one
``a`` side and one ``b`` side: the kernel fills those tables.

The floor shapes beyond the box (:mod:`pipeline.layout_shapes`): Manhattan polygons, their steps
and the orientation consistency of the rays they explain. A floor polygon is ``(n, 2)`` vertices
(a, b), m, counter-clockwise, every edge along ``a`` or ``b``, with a flag per edge (edge ``k``
from vertex ``k`` to ``k + 1``): closed (a wall) or open (the floor stops at the evidence; a ray
through it meets no wall). A *step* of edge ``k`` moves its part ``t0 <= along <= t1`` to the
offset ``d``: a rectangle added beyond the wall or cut from the floor, two corners more when the
part ends at a corner of the polygon, four for a notch in the middle of the wall. Each edge
pixel's ray meets the first edge of the polygon it crosses (a closed one: the wall, up to its
height; an open one: no wall) and is consistent as for a box (:func:`_consistent`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: line classes (as :mod:`pipeline.vanishing` labels them)
_VERTICAL, _ALONG_A, _ALONG_B = 1, 2, 3


@njit(cache=True, nogil=True, inline="always")
def _consistent(cls, height, h, c, wall_class):
    """Whether a pixel of line class ``cls`` may lie where its ray meets the box: the floor or
    the ceiling (``height`` below ``-h`` or above ``c``: horizontal lines only), else a wall,
    where every class but the horizontal one across the wall (``wall_class``) may lie."""
    if height < -h or height > c:
        return cls != _VERTICAL
    return cls != wall_class


@njit(cache=True, nogil=True)
def _quadrant_scores(bearings, classes, weights, sa, sb, offsets_a, offsets_b, ceilings, h, out):
    """Add each pixel's consistency to ``out[k, i, j]`` (ceiling k, a-offset i, b-offset j).

    Parameters
    ----------
    bearings : (P, 3) float64
        Unit bearings in the layout frame (a, b, up).
    classes : (P,) int8
        1 vertical, 2 along a, 3 along b (others are skipped).
    weights : (P,) float64
    sa, sb : float
        The quadrant: +1 or -1 for the signs of a and b.
    offsets_a : (K, NA) float64
        Distance (> 0) of the ``a = sa * d`` wall per ceiling hypothesis; inf: no wall.
    offsets_b : (K, NB) float64
    ceilings : (K,) float64
        Ceiling heights above the camera, m.
    h : float
        Floor depth below the camera, m.
    out : (K, NA, NB) float64
    """
    P = bearings.shape[0]
    K, NA = offsets_a.shape
    NB = offsets_b.shape[1]
    for p in range(P):
        cls = classes[p]
        if cls != _VERTICAL and cls != _ALONG_A and cls != _ALONG_B:
            continue
        x = bearings[p, 0] * sa
        y = bearings[p, 1] * sb
        if x <= 0.0 or y <= 0.0:
            continue
        z = bearings[p, 2]
        w = weights[p]
        for k in range(K):
            c = ceilings[k]
            for i in range(NA):
                ta = offsets_a[k, i] / x
                for j in range(NB):
                    tb = offsets_b[k, j] / y
                    t = ta if ta < tb else tb
                    # the wall a = const spans b and the vertical, b = const a and the vertical
                    wall = _ALONG_A if ta < tb else _ALONG_B
                    if _consistent(cls, t * z, h, c, wall):
                        out[k, i, j] += w


@njit(cache=True, nogil=True)
def _boundary_lines(B, starts, counts, axis, h, sin_min, below, above, median, lo, hi):
    """Per horizontal line, whether it may be a wall's floor or ceiling boundary and where
    (:func:`pipeline.layout._candidates`).

    Parameters
    ----------
    B : (P, 3) float64
        The lines' pixels' bearings (layout frame: a, b, up), line by line.
    starts, counts : (L,) int64
        Line ``i`` owns ``B[starts[i]:starts[i] + counts[i]]`` (``counts`` >= 1).
    axis : (L,) int64
        0: the line runs along ``a``, 1: along ``b``.
    h : float
        The camera's height above the floor, m.
    sin_min : float
        A line is below (above) the horizon when every pixel's ``up`` is below ``-sin_min``
        (above ``sin_min``).
    below, above : (L,) bool
        Set: the line is wholly below, above the horizon.
    median, lo, hi : (L,) float64
        Set: the median of its pixels' perpendicular coordinates and the extent of their
        coordinates along it, on the floor plane ``up = -h`` (below) or per unit of the
        ceiling's height ``up = 1`` (above); NaN when it is neither.
    """
    for i in range(starts.shape[0]):
        s0, m = starts[i], counts[i]
        low, high = np.inf, np.inf  # the least -up and the least up
        for p in range(s0, s0 + m):
            low = min(low, -B[p, 2])
            high = min(high, B[p, 2])
        below[i] = low > sin_min
        above[i] = high > sin_min
        median[i] = lo[i] = hi[i] = np.nan
        if not (below[i] or above[i]):  # no candidate (and a pixel may be on the horizon)
            continue
        ax = axis[i]
        across = np.empty(m)
        a_lo, a_hi = np.inf, -np.inf
        for r in range(m):
            p = s0 + r
            up = B[p, 2]
            scale = h / -up if below[i] else 1.0 / up
            along = B[p, ax] * scale
            across[r] = B[p, 1 - ax] * scale
            a_lo = min(a_lo, along)
            a_hi = max(a_hi, along)
        across.sort()
        mid = m // 2
        median[i] = across[mid] if m % 2 == 1 else 0.5 * (across[mid - 1] + across[mid])
        lo[i], hi[i] = a_lo, a_hi


@njit(cache=True, nogil=True)
def _floor_before_lines(points, axes, offsets, lo, hi, tol, out):
    """Count, per floor candidate, the points that lie on the floor before it at its azimuths.

    Parameters
    ----------
    points : (P, 2) float64
        Floor-plane points (a, b), m: where the rays of vertical-line pixels meet the floor.
    axes : (C,) int64
        0: the candidate runs along ``a`` (at ``b = offset``), 1: along ``b``.
    offsets, lo, hi : (C,) float64
        Its perpendicular coordinate and its extent along itself, m.
    tol : (C,) float64
        A point counts only when nearer than ``|offset| - tol`` across.
    out : (C,) float64
        Incremented by the points' count.
    """
    P = points.shape[0]
    for c in range(offsets.shape[0]):
        d = abs(offsets[c])
        sign = 1.0 if offsets[c] > 0.0 else -1.0
        n = 0
        for p in range(P):
            if axes[c] == 0:
                along, across = points[p, 0], points[p, 1] * sign
            else:
                along, across = points[p, 1], points[p, 0] * sign
            if across <= 0.0 or across >= d - tol[c]:
                continue
            at_line = along * d / across  # where the point's azimuth meets the candidate
            if lo[c] <= at_line <= hi[c]:
                n += 1
        out[c] += n


#: orientation labels of :func:`_orientation_map` (the surface's normal): none, the vertical
#: (floor or ceiling), ``a`` (a wall ``a = const``), ``b`` (a wall ``b = const``)
_OM_NONE, _OM_UP, _OM_A, _OM_B = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def _binned(v):
    """A bucket index of the values ``v`` (M,) for range queries: (the order of the values by
    bucket, each bucket's start in it (B + 1,), the lowest value, buckets per unit); the bucket
    of a value, :func:`_bucket`, never decreases with it."""
    m = v.shape[0]
    nb = m // 8 + 1
    lo, hi = np.inf, -np.inf
    for r in range(m):
        lo = min(lo, v[r])
        hi = max(hi, v[r])
    scale = nb / (hi - lo) if hi > lo else 0.0
    start = np.zeros(nb + 1, np.int64)
    for r in range(m):
        start[_bucket(v[r], lo, scale, nb) + 1] += 1
    for b in range(nb):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(m, np.int64)
    for r in range(m):
        b = _bucket(v[r], lo, scale, nb)
        order[fill[b]] = r
        fill[b] += 1
    return order, start, lo, scale


@njit(cache=True, nogil=True, inline="always")
def _bucket(x, lo, scale, nb):
    """The bucket of ``x`` in :func:`_binned`'s index (clamped to the buckets)."""
    f = (x - lo) * scale
    if not f > 0.0:  # below the lowest (or NaN)
        return 0
    if f >= nb - 1:
        return nb - 1
    return int(f)


@njit(cache=True, nogil=True, inline="always")
def _nearest_across(order, start, b_lo, b_scale, pv, pc, lo, hi, c0, touch):
    """(below, above): the nearest sweep coordinates ``pc`` below and above ``c0`` of the
    projected points whose ``pv`` lies in the segment's extent ``[lo, hi]`` (-inf, inf: none),
    visiting only the buckets of :func:`_binned`'s index ``(order, start, b_lo, b_scale)`` of
    ``pv`` that the extent covers; points within ``touch`` rad of the segment's great circle
    (where another line meets it) are left out. The coordinates as in
    :func:`_orientation_map`."""
    below, above = -np.inf, np.inf
    nb = start.shape[0] - 1
    for r in range(
        start[_bucket(lo, b_lo, b_scale, nb)], start[_bucket(hi, b_lo, b_scale, nb) + 1]
    ):
        t = order[r]
        v = pv[t]
        if v < lo or v > hi:
            continue
        c = pc[t]
        # the angle between the point and the segment, about (c - c0) * w^2 / w_v
        if abs(c - c0) < touch * (1.0 + v * v + c0 * c0) / np.sqrt(1.0 + v * v):
            continue
        if c > c0:
            above = min(above, c)
        else:
            below = max(below, c)
    return below, above


@njit(cache=True, nogil=True)
def _projected(X, classes, cls, n, j, k, sgn, min_w):
    """The rows of ``X`` (N, 3) (of class ``cls`` of ``classes``; any when ``cls`` < 0) on the
    hemisphere ``w = sgn X_n >= min_w``, in the gnomonic projection of :func:`_orientation_map`:
    their indices (M,), ``X_j / w`` and ``X_k / w`` (M,) each, and :func:`_binned`'s index of
    each of the two."""
    idx = np.empty(X.shape[0], np.int64)
    m = 0
    for t in range(X.shape[0]):
        if cls >= 0 and classes[t] != cls:
            continue
        if sgn * X[t, n] < min_w:
            continue
        idx[m] = t
        m += 1
    idx = idx[:m]
    pj, pk = np.empty(m), np.empty(m)
    for r in range(m):
        w = sgn * X[idx[r], n]
        pj[r] = X[idx[r], j] / w
        pk[r] = X[idx[r], k] / w
    return idx, pj, pk, _binned(pj), _binned(pk)


@njit(cache=True, nogil=True)
def _orientation_map(
    points, offsets, classes, blockers, blocker_classes, samples, min_w, touch_rad, out
):
    """Lee, Hebert, Kanade 2009's orientation map on the sphere: each sample direction's
    surface orientation from the sweeps of the lines that bound it.

    A surface of normal ``n`` (one of the layout axes a, b, up) holds lines along the two other
    axes ``j``, ``k``. In the gnomonic projection of the hemisphere ``s n . X > 0`` on the plane
    ``s n . X = 1`` (coordinates ``p = X_j / (s X_n)``, ``q = X_k / (s X_n)``) a line along ``j``
    is a segment of constant ``q`` and a line along ``k`` one of constant ``p``, and moving a
    line along ``k`` (the paper's sweep towards or away from the vanishing point of ``k``)
    moves its segment along ``q``: the swept region is an axis-parallel rectangle, on the sphere
    as in the image. As in the paper, each sweep stops before the first pixel of a line along
    ``n`` (which cannot lie on that surface) that it would cover; a pixel within ``touch_rad``
    of the line (a vertical line standing on a floor line, a corner) is where the two meet, and
    stops neither way. A sample may have normal
    ``n`` when it is swept by the lines of both axes, by one of them from both sides (the
    "between" map of Lee et al.'s code: a sample swept from one side by each is often a wall
    beyond a floor's boundary line, whose sweep no vertical line stopped); it gets the normal
    when no other qualifies.

    A wall's horizontal line is swept towards the horizon freely (a wall spans the camera's
    height, between the floor and the ceiling) but away from it only up to the next line of its
    direction over its extent: below the horizon its lowest line is where the wall may meet
    the floor (most often the wall-floor boundary itself), above it its highest where it may
    meet the ceiling, so a sweep past them labels the floor or the ceiling a wall (an L's
    floor in front of its walls, where furniture's vertical lines close the sweep from both
    sides).

    Parameters
    ----------
    points : (P, 3) float64
        Unit bearings (layout frame: a, b, up) of the lines' pixels, line by line.
    offsets : (L + 1,) int64
        Line ``i`` owns ``points[offsets[i]:offsets[i + 1]]``.
    classes : (L,) int8
        1 vertical, 2 along a, 3 along b (others are skipped).
    blockers, blocker_classes : (Q, 3) float64, (Q,) int8
        The pixels that stop sweeps (thinned line pixels) and their classes.
    samples : (N, 3) float64
        Unit directions of the map (layout frame).
    min_w : float
        A line or sample with ``s n . X`` below this is not on the hemisphere (its projection
        is ill-conditioned).
    touch_rad : float
        Blockers nearer than this angle to the swept line's great circle do not stop it, rad.
    out : (N,) int8
        Set to the orientation: 0 none, 1 floor/ceiling, 2 wall ``a = const``, 3 wall
        ``b = const``.
    """
    N = samples.shape[0]
    L = classes.shape[0]
    # swept[o, slot, side, s]: sample s swept for normal o by a line along j (slot 0) or along k
    # (slot 1), from the side of lower (side 0) or higher (side 1) sweep coordinate
    swept = np.zeros((3, 2, 2, N), np.bool_)
    axis_class = (2, 3, 1)  # the class of a line along a, b, up
    for o in range(3):
        # the normal's axis n (up, a, b) and the two axes j, k of the surface's lines
        n, j, k = (2, 0, 1) if o == 0 else ((0, 1, 2) if o == 1 else (1, 0, 2))
        for sgn in (1.0, -1.0):
            # the blockers (of lines along n) and the samples on the hemisphere, projected once
            # for every line (each line's loops visit only those within its extent: the same
            # values and tests, in another order, on outcomes that do not depend on it)
            _, bj, bk, bin_bj, bin_bk = _projected(
                blockers, blocker_classes, axis_class[n], n, j, k, sgn, min_w
            )
            sidx, sj, sk, bin_sj, bin_sk = _projected(
                samples, blocker_classes, -1, n, j, k, sgn, min_w
            )
            # on a wall (o > 0) the pixels of its horizontal lines (along j), for the bound of
            # each one's sweep away from the horizon (the next line of its direction)
            _, hj, hk, bin_hj, _ = _projected(
                blockers, blocker_classes, axis_class[j], n, j, k, sgn, min_w
            )
            for i in range(L):
                cl = classes[i]
                if cl == axis_class[j]:
                    slot, const_ax, var_ax = 0, k, j
                elif cl == axis_class[k]:
                    slot, const_ax, var_ax = 1, j, k
                else:
                    continue
                if offsets[i + 1] <= offsets[i]:
                    continue
                # the segment: its constant coordinate (mean) and its extent along the other
                c0 = 0.0
                lo, hi = np.inf, -np.inf
                ok = True
                for t in range(offsets[i], offsets[i + 1]):
                    w = sgn * points[t, n]
                    if w < min_w:
                        ok = False
                        break
                    c0 += points[t, const_ax] / w
                    v = points[t, var_ax] / w
                    lo = min(lo, v)
                    hi = max(hi, v)
                if not ok:
                    continue
                c0 /= offsets[i + 1] - offsets[i]
                if slot == 0:  # v along j, c along k
                    bv, bc, (border, bstart, blo, bscale) = bj, bk, bin_bj
                    sv, sc, (sorder, sstart, slo, sscale) = sj, sk, bin_sj
                else:
                    bv, bc, (border, bstart, blo, bscale) = bk, bj, bin_bk
                    sv, sc, (sorder, sstart, slo, sscale) = sk, sj, bin_sk
                # the sweep in each direction stops at the nearest blocker over the extent
                up_stop, down_stop = np.inf, -np.inf
                if o > 0 and slot == 0:  # a wall's horizontal line: c0 is its height's sign
                    horder, hstart, hlo, hscale = bin_hj
                    below, above = _nearest_across(
                        horder, hstart, hlo, hscale, hj, hk, lo, hi, c0, touch_rad
                    )
                    # none beyond it: it is the lowest (highest) line, not swept away at all
                    if c0 < 0.0:
                        down_stop = below if below > -np.inf else c0
                    elif c0 > 0.0:
                        up_stop = above if above < np.inf else c0
                below, above = _nearest_across(
                    border, bstart, blo, bscale, bv, bc, lo, hi, c0, touch_rad
                )
                up_stop, down_stop = min(up_stop, above), max(down_stop, below)
                nb = sstart.shape[0] - 1
                r0 = sstart[_bucket(lo, slo, sscale, nb)]
                r1 = sstart[_bucket(hi, slo, sscale, nb) + 1]
                for r in range(r0, r1):
                    t = sorder[r]
                    v = sv[t]
                    if v < lo or v > hi:
                        continue
                    c = sc[t]
                    if c0 <= c < up_stop:  # the line below it, swept up
                        swept[o, slot, 0, sidx[t]] = True
                    elif down_stop < c < c0:
                        swept[o, slot, 1, sidx[t]] = True
    for s in range(N):
        label = 0
        count = 0
        for o in range(3):
            j_any = swept[o, 0, 0, s] or swept[o, 0, 1, s]
            k_any = swept[o, 1, 0, s] or swept[o, 1, 1, s]
            j_both = swept[o, 0, 0, s] and swept[o, 0, 1, s]
            k_both = swept[o, 1, 0, s] and swept[o, 1, 1, s]
            if (j_both and k_any) or (k_both and j_any):
                label = o + 1
                count += 1
        out[s] = label if count == 1 else _OM_NONE


@njit(cache=True, nogil=True)
def _orientation_quadrant_scores(samples, labels, sa, sb, offsets_a, offsets_b, ceilings, h, out):
    """Add, per box, the samples whose orientation (:func:`_orientation_map`) agrees with the
    surface their ray meets (Lee et al. 2009's agreement of a layout with the orientation map:
    a horizontal surface, floor or ceiling, against a wall; which of the two walls is left out,
    as on real rooms the map confuses them 2-3.6x as often as walls and floors) to
    ``out[k, i, j]``; the arguments as :func:`_quadrant_scores`' (``labels`` (N,) int8 in place
    of the classes; unlabelled samples are skipped, each labelled one weighs 1)."""
    N = samples.shape[0]
    K, NA = offsets_a.shape
    NB = offsets_b.shape[1]
    for p in range(N):
        lab = labels[p]
        if lab == _OM_NONE:
            continue
        x = samples[p, 0] * sa
        y = samples[p, 1] * sb
        if x <= 0.0 or y <= 0.0:
            continue
        z = samples[p, 2]
        horizontal = lab == _OM_UP
        for k in range(K):
            c = ceilings[k]
            for i in range(NA):
                ta = offsets_a[k, i] / x
                for j in range(NB):
                    tb = offsets_b[k, j] / y
                    t = ta if ta < tb else tb
                    height = t * z
                    if (height < -h or height > c) == horizontal:
                        out[k, i, j] += 1.0


@njit(cache=True, nogil=True)
def _lowest_weights(perp, az, labels, d, tol, a0, a1, w, span, wall_label):
    """(M,) float64 each of one side's M floor lines' weight less the pixels of the nearer lines
    that contradict it (NaN: none does): :func:`pipeline.layout._lowest_on_wall`'s loops.

    ``perp``, ``az`` (N,) the orientation map's floor points ahead of the side: distance along
    the side's normal (m) and azimuth from it (rad); ``labels`` (N,) int64 their labels (1
    floor, ``wall_label`` the side's wall); ``d``, ``tol``, ``a0``, ``a1``, ``w``, ``span`` (M,)
    float64 the lines' distance, merge tolerance (m), azimuth extent (rad), weight and span.
    Line ``k`` contradicts line ``u`` where it is nearer (beyond both tolerances), their
    azimuths overlap and, between them, more of the map's points are wall than floor; ``u``
    loses ``min(w[u] * covered share, sum of w[k] over the overlaps)``."""
    m = d.shape[0]
    out = np.full(m, np.nan)
    z0s = np.empty(m)
    z1s = np.empty(m)
    for u in range(m):
        nc = 0
        lost = 0.0
        hi = d[u] - tol[u]
        for k in range(m):
            lo = d[k] + tol[k]
            if not lo < hi:
                continue
            z0 = max(a0[u], a0[k])
            z1 = min(a1[u], a1[k])
            if z1 <= z0:
                continue
            n_wall = 0
            n_floor = 0
            for p in range(perp.shape[0]):
                if lo < perp[p] < hi and z0 <= az[p] <= z1:
                    if labels[p] == wall_label:
                        n_wall += 1
                    elif labels[p] == 1:
                        n_floor += 1
            if n_wall > n_floor:
                z0s[nc] = z0
                z1s[nc] = z1
                nc += 1
                lost += w[k] * (z1 - z0) / span[k]  # its pixels there
        if nc == 0:
            continue
        order = np.argsort(z0s[:nc])
        share = 0.0
        reach = a0[u]  # the union of the covered azimuths, swept in order
        for j in order:
            if z1s[j] > reach:
                share += z1s[j] - max(z0s[j], reach)
                reach = z1s[j]
        out[u] = w[u] - min(w[u] * share / span[u], lost)
    return out


# --------------------------------------------------------- floor shapes beyond the box


@njit(cache=True, nogil=True)
def _edge_rows(V, n, E):
    """``E[k]`` = (1.0 when edge k of the polygon ``V`` runs along a, else 0.0; its offset
    across; lo, hi along it): the edges as :func:`_first_hit` tests them, made once per polygon
    and not once per ray."""
    for k in range(n):
        k1 = k + 1 if k + 1 < n else 0
        a0, b0, a1, b1 = V[k, 0], V[k, 1], V[k1, 0], V[k1, 1]
        if b0 == b1:  # along a, at b = b0
            E[k, 0], E[k, 1], E[k, 2], E[k, 3] = 1.0, b0, min(a0, a1), max(a0, a1)
        else:
            E[k, 0], E[k, 1], E[k, 2], E[k, 3] = 0.0, a0, min(b0, b1), max(b0, b1)


@njit(cache=True, nogil=True, inline="always")
def _first_hit(x, y, E, closed, n):
    """(distance along the horizontal ray (x, y) from the origin to the first edge it crosses,
    whether that edge is a wall, the class of line that cannot lie on it); inf when none is
    crossed. ``E``: the polygon's :func:`_edge_rows`."""
    best = np.inf
    wall = 0
    ok = False
    for k in range(n):
        if E[k, 0] == 1.0:  # along a, at b = E[k, 1]
            if y == 0.0:
                continue
            t = E[k, 1] / y
            at = t * x
            cls = _ALONG_B  # a wall b = const spans a and the vertical
        else:
            if x == 0.0:
                continue
            t = E[k, 1] / x
            at = t * y
            cls = _ALONG_A
        if t > 0.0 and E[k, 2] <= at <= E[k, 3] and t < best:
            best, wall, ok = t, cls, closed[k]
    return best, ok, wall


@njit(cache=True, nogil=True, inline="always")
def _pixel(cls, z, w, t, ok, wall, h, c):
    """The weight ``w`` when a pixel of class ``cls`` (elevation sine ``z``) whose ray first
    crosses the outline at ``t`` (a wall when ``ok``) is consistent, else 0."""
    if cls < 1 or cls > 3:
        return 0.0
    if not ok:  # an open side or none: the ray goes on to the floor or the ceiling
        t, wall = np.inf, 0
    return w if _consistent(cls, t * z, h, c, wall) else 0.0


@njit(cache=True, nogil=True)
def polygon_consistency(bearings, classes, weights, V, closed, h, c, out, reach):
    """``out[p]`` = ``weights[p]`` when pixel p is consistent with the floor polygon, else 0;
    ``reach[p]`` where its ray first crosses the outline (per unit of its horizontal
    component; inf: never).

    Parameters
    ----------
    bearings : (P, 3) float64
        Unit bearings (a, b, up).
    classes : (P,) int8
        1 vertical, 2 along a, 3 along b (others are never consistent).
    weights : (P,) float64
    V : (n, 2) float64
        The polygon (module docstring); ``closed`` (n,) bool its edges' flags.
    h, c : float
        Floor depth below and ceiling height above the camera, m.
    out, reach : (P,) float64
    """
    n = V.shape[0]
    E = np.empty((n, 4))
    _edge_rows(V, n, E)
    for p in range(bearings.shape[0]):
        t, ok, wall = _first_hit(bearings[p, 0], bearings[p, 1], E, closed, n)
        reach[p] = t
        out[p] = _pixel(classes[p], bearings[p, 2], weights[p], t, ok, wall, h, c)


@njit(cache=True, nogil=True)
def stepped_polygon(V, closed, k, d, t0, t1, margin, out_v, out_c):
    """The polygon with edge ``k``'s part ``[t0, t1]`` (along it) moved to the offset ``d``:
    written to ``out_v`` (m, 2), ``out_c`` (m,) (m >= n + 4); returns its vertex count, 0 when
    it is no valid floor (self-crossing, the origin not inside by ``margin`` m, folded).

    The joins at the ends take the flag of the edge they continue when the part ends at a
    corner (a step of a wall next to an open side stays open there); the moved part and a join
    inside the wall are walls. Collinear and coincident vertices are merged.
    """
    n = V.shape[0]
    p0, p1 = V[k], V[(k + 1) % n]
    ax = 0 if p0[1] == p1[1] else 1  # the edge runs along a (0) or b (1)
    D = p0[1 - ax]
    rising = p1[ax] > p0[ax]
    s0, s1 = (t0, t1) if rising else (t1, t0)
    m = 0
    W = np.empty((n + 4, 2))
    C = np.empty(n + 4, np.bool_)
    for i in range(n):
        W[m] = V[i]
        C[m] = closed[i]
        m += 1
        if i == k:
            # (s0, D), (s0, d), (s1, d), (s1, D): each flag is that of the edge it starts
            join0 = closed[(k - 1) % n] if s0 == p0[ax] else True
            join1 = closed[(k + 1) % n] if s1 == p1[ax] else True
            for along, across, flag in (
                (s0, D, join0),
                (s0, d, True),
                (s1, d, join1),
                (s1, D, closed[k]),
            ):
                W[m, ax], W[m, 1 - ax] = along, across
                C[m] = flag
                m += 1
    m = _normalise(W, C, m)
    if m < 4 or not _valid(W, C, m, margin):
        return 0
    for i in range(m):
        out_v[i] = W[i]
        out_c[i] = C[i]
    return m


@njit(cache=True, nogil=True)
def _normalise(W, C, m):
    """Drop zero-length edges and merge collinear neighbours in place; returns the count."""
    changed = True
    while changed and m >= 3:
        changed = False
        for i in range(m):
            a, b, q = W[(i - 1) % m], W[i], W[(i + 1) % m]
            if a[0] == b[0] and a[1] == b[1]:  # edge i - 1 has no length: it goes
                drop, flag = i, C[i]
            elif (a[0] == b[0] == q[0]) or (a[1] == b[1] == q[1]):
                ax = 1 if a[0] == b[0] else 0
                lo, hi = min(a[ax], q[ax]), max(a[ax], q[ax])
                if lo <= b[ax] <= hi:  # straight on
                    if C[(i - 1) % m] != C[i]:
                        continue
                    drop, flag = i, C[i]
                elif (b[ax] > hi) == (q[ax] >= a[ax]):  # folded back short of a
                    drop, flag = i, C[(i - 1) % m]
                else:  # folded back past a
                    drop, flag = i, C[i]
            else:
                continue
            prev = (drop - 1) % m
            C[prev] = flag
            for j in range(drop, m - 1):
                W[j] = W[j + 1]
                C[j] = C[j + 1]
            m -= 1
            changed = True
            break
    return m


@njit(cache=True, nogil=True)
def _valid(W, C, m, margin):
    """A simple counter-clockwise rectilinear polygon with the origin inside, at least
    ``margin`` from every edge."""
    area = 0.0
    inside = False
    for i in range(m):
        a, b = W[i], W[(i + 1) % m]
        if a[0] != b[0] and a[1] != b[1]:
            return False
        area += a[0] * b[1] - b[0] * a[1]
        # crossing number of the ray from the origin along +a
        if (a[1] > 0.0) != (b[1] > 0.0) and a[0] == b[0] and a[0] > 0.0:
            inside = not inside
        # distance from the origin to the edge
        if a[1] == b[1]:
            lo, hi, off, at = min(a[0], b[0]), max(a[0], b[0]), a[1], 0.0
        else:
            lo, hi, off, at = min(a[1], b[1]), max(a[1], b[1]), a[0], 0.0
        gap = 0.0 if lo <= at <= hi else min(abs(lo - at), abs(hi - at))
        if off * off + gap * gap < margin * margin:
            return False
    if area <= 0.0 or not inside:
        return False
    for i in range(m):
        a, b = W[i], W[(i + 1) % m]
        for j in range(i + 2, m):
            if i == 0 and j == m - 1:
                continue
            p, q = W[j], W[(j + 1) % m]
            if _segments_touch(a, b, p, q):
                return False
    return True


@njit(cache=True, nogil=True, inline="always")
def _segments_touch(a, b, p, q):
    """Whether two axis-parallel segments share a point."""
    return max(min(a[0], b[0]), min(p[0], q[0])) <= min(max(a[0], b[0]), max(p[0], q[0])) and max(
        min(a[1], b[1]), min(p[1], q[1])
    ) <= min(max(a[1], b[1]), max(p[1], q[1]))


@njit(cache=True, nogil=True)
def _support(V, closed, n, M, merge_m, merge_rel):
    """Edge pixels of the candidate lines ``M`` (L, 5: axis, offset, lo, hi, weight; m) that a
    closed edge explains as its boundary: same direction and side, offset within
    ``max(merge_m, merge_rel * offset)``, at least half of it over the edge (+- merge_m)."""
    total = 0.0
    for r in range(M.shape[0]):
        axis, off, lo, hi = M[r, 0], M[r, 1], M[r, 2], M[r, 3]
        for k in range(n):
            if not closed[k]:
                continue
            p0, p1 = V[k], V[(k + 1) % n]
            ax = 0 if p0[1] == p1[1] else 1
            D = p0[1 - ax]
            if ax != axis or D * off <= 0.0:
                continue
            if abs(off - D) >= max(merge_m, merge_rel * abs(D)):
                continue
            e0 = min(p0[ax], p1[ax]) - merge_m
            e1 = max(p0[ax], p1[ax]) + merge_m
            if min(hi, e1) - max(lo, e0) >= 0.5 * (hi - lo):
                total += M[r, 4]
                break
    return total


@njit(cache=True, nogil=True)
def step_gains(V, closed, steps, rays, classes, weights, now, reach, azimuth, M, h, c, params, out):
    """Per step of the polygon (``V``, ``closed``), the evidence it explains more than the
    polygon: the consistency of the rays it changes plus ``params[3]`` times the boundary
    support (:func:`_support`); -inf when the step gives no valid floor.

    Parameters
    ----------
    steps : (S, 4) float64
        Edge index, new offset d, t0, t1 (m, along the edge).
    rays, classes, weights, now, reach, azimuth : (2P, ...)
        The edge pixels sorted by azimuth (atan2(b, a), rad) and repeated once with the azimuth
        plus 2 pi (so that any arc is one run); ``now``, ``reach`` their consistency with ``V``
        and where their rays leave it (:func:`polygon_consistency`).
    M : (L, 5) float64
        Candidate lines (see :func:`_support`).
    h, c : float
        Floor depth below and ceiling height above the camera, m.
    params : (4,) float64
        margin (m: the origin's least distance to a wall), merge_m, merge_rel, boundary scale.
    out : (S,) float64
    """
    n = V.shape[0]
    P = rays.shape[0] // 2
    margin, merge_m, merge_rel, scale = params[0], params[1], params[2], params[3]
    W = np.empty((n + 4, 2))
    Cw = np.empty(n + 4, np.bool_)
    base = _support(V, closed, n, M, merge_m, merge_rel)
    E = np.empty((n + 4, 4))
    for s in range(steps.shape[0]):
        k = int(steps[s, 0])
        d, t0, t1 = steps[s, 1], steps[s, 2], steps[s, 3]
        m = stepped_polygon(V, closed, k, d, t0, t1, margin, W, Cw)
        if m == 0:
            out[s] = -np.inf
            continue
        # the polygons differ only inside the rectangle between the old and the new offset:
        # only the rays through it can meet another surface
        p0, p1 = V[k], V[(k + 1) % n]
        ax = 0 if p0[1] == p1[1] else 1
        D = p0[1 - ax]
        ca = np.empty(4)
        corners = ((t0, D), (t0, d), (t1, d), (t1, D))
        mid_a = 0.5 * (t0 + t1) if ax == 0 else 0.5 * (D + d)
        mid_b = 0.5 * (D + d) if ax == 0 else 0.5 * (t0 + t1)
        mid = np.arctan2(mid_b, mid_a)
        for i in range(4):
            along, across = corners[i]
            a, b = (along, across) if ax == 0 else (across, along)
            dz = np.arctan2(b, a) - mid
            ca[i] = (dz + np.pi) % (2.0 * np.pi) - np.pi
        lo = mid + ca.min()
        if lo < -np.pi:
            lo += 2.0 * np.pi
        elif lo >= np.pi:
            lo -= 2.0 * np.pi
        i0 = np.searchsorted(azimuth[:P], lo)
        i1 = np.searchsorted(azimuth, lo + (ca.max() - ca.min()), side="right")
        # a ray changes only when it reaches the rectangle before it leaves the polygon
        a_lo, a_hi = (min(t0, t1), max(t0, t1)) if ax == 0 else (min(D, d), max(D, d))
        b_lo, b_hi = (min(D, d), max(D, d)) if ax == 0 else (min(t0, t1), max(t0, t1))
        gain = 0.0
        _edge_rows(W, m, E)
        for p in range(i0, min(i1, 2 * P)):
            x, y = rays[p, 0], rays[p, 1]
            if x == 0.0 or y == 0.0:
                enter = 0.0  # on an axis: scored in full
            else:
                ta0, ta1 = a_lo / x, a_hi / x
                tb0, tb1 = b_lo / y, b_hi / y
                enter = max(min(ta0, ta1), min(tb0, tb1))
            if enter > reach[p] * (1.0 + 1e-9):
                continue
            t, ok, wall = _first_hit(x, y, E, Cw, m)
            gain += _pixel(classes[p], rays[p, 2], weights[p], t, ok, wall, h, c) - now[p]
        out[s] = gain + scale * (_support(W, Cw, m, M, merge_m, merge_rel) - base)


@njit(cache=True, nogil=True)
def wall_coverage(edges, olds, M, h, c, view_lo, view_hi, tol_m, tol_rel, step):
    """(share, length m) of the closed edges of a polygon that are not closed edges of another
    and are in view, under their boundary lines (:func:`pipeline.layout_shapes._coverage`),
    sampled every ``step`` m along them.

    Parameters
    ----------
    edges : (n, 5) float64
        Per edge of the polygon: axis it runs along (0: a, 1: b), offset across, lo, hi along,
        closed (1.0) or open (0.0).
    olds : (q, 5) float64
        The other polygon's closed edges (the same columns): their parts are left out (none:
        every closed edge counts).
    M : (L, 5) float64
        Candidate lines: axis, offset, lo, hi (m), weight.
    h, c : float
        Floor depth below and ceiling height above the camera, m.
    view_lo, view_hi : float
        The sines of the lowest and highest elevation the camera sees: a wall's point is in
        view when the segment to it crosses no other edge and its floor boundary is at or above
        ``view_lo`` or its ceiling boundary at or below ``view_hi``.
    tol_m, tol_rel : float
        A candidate is on an edge when its offset is within ``max(tol_m, tol_rel * |offset|)``.
    step : float
        m.
    """
    n = edges.shape[0]
    seen = 0
    covered = 0
    for e in range(n):
        if edges[e, 4] == 0.0:
            continue
        axis, offset, lo, hi = int(edges[e, 0]), edges[e, 1], edges[e, 2], edges[e, 3]
        tol = max(tol_m, tol_rel * abs(offset))
        for i in range(max(int((hi - lo) / step), 1)):
            t = lo + step * (i + 0.5)
            fresh = True
            for o in range(olds.shape[0]):
                if int(olds[o, 0]) == axis and abs(olds[o, 1] - offset) < 1e-9:
                    if t >= olds[o, 2] - 1e-9 and t <= olds[o, 3] + 1e-9:
                        fresh = False
            if not fresh:
                continue
            px, py = (t, offset) if axis == 0 else (offset, t)
            blocked = False
            for f in range(n):
                ax_f = int(edges[f, 0])
                across = py if ax_f == 0 else px  # the point's coordinate across edge f
                if across == 0.0:  # the sight line runs along the edge's line: no crossing
                    continue
                s = edges[f, 1] / across  # where the sight line meets the edge's line
                at = s * (px if ax_f == 0 else py)
                if s > 0 and s < 1 - 1e-6 and at >= edges[f, 2] and at <= edges[f, 3]:
                    blocked = True
            if blocked:
                continue
            r = np.sqrt(px * px + py * py)
            if not (-h / np.hypot(r, h) >= view_lo or c / np.hypot(r, c) <= view_hi):
                continue
            seen += 1
            for m in range(M.shape[0]):
                if int(M[m, 0]) != axis or not M[m, 1] * offset > 0:
                    continue
                if abs(M[m, 1] - offset) < tol and t >= M[m, 2] and t <= M[m, 3]:
                    covered += 1
                    break
    if seen == 0:
        return 0.0, 0.0
    return covered / seen, seen * step
