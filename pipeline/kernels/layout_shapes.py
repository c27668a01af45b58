"""numba kernels of the floor shapes beyond the box (:mod:`pipeline.layout_shapes`): Manhattan
polygons, their steps and the orientation consistency of the rays they explain.

A floor polygon is ``(n, 2)`` vertices (a, b), m, counter-clockwise, every edge along ``a`` or
``b``, with a flag per edge (edge ``k`` from vertex ``k`` to ``k + 1``): closed (a wall) or
open (the floor stops at the evidence; a ray through it meets no wall). A *step* of edge ``k``
moves its part ``t0 <= along <= t1`` to the offset ``d``: a rectangle added beyond the wall or
cut from the floor, two corners more when the part ends at a corner of the polygon, four for a
notch in the middle of the wall. Each edge pixel's ray meets the first edge of the polygon it
crosses (a closed one: the wall, up to its height; an open one: no wall) and is consistent as
in :mod:`pipeline.kernels.layout`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pipeline.kernels.layout import _consistent

#: line classes (as :mod:`pipeline.vanishing` labels them)
_ALONG_A, _ALONG_B = 2, 3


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
