"""numba kernel of the layout's fusion over frames (:mod:`pipeline.layout_fusion`): the merge of
the window's wall candidates into one per boundary line.

A loop over the pieces (a few hundred in a window of five frames) and the groups formed so far:
in Python it was most of a fused search's bookkeeping (about 10 ms a window here).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def merge_pieces(axis, ceiling, offset, lo, hi, weight, frame, tol, frames, group, out):
    """Group the pieces, taken in their order (the heaviest first), as
    :func:`pipeline.layout_fusion.merge` describes: each joins the group of its axis, kind and
    side whose offset is nearest, within its ``tol``, among those with no piece of its frame
    yet (the first such group on a tie), else it starts a new one.

    Parameters
    ----------
    axis : (P,) int64
        0: along ``a``, 1: along ``b``.
    ceiling : (P,) bool
        An upper line (offset per unit of the ceiling's height).
    offset, lo, hi : (P,) float64
        Its perpendicular coordinate and extent along itself (m, or per unit of the ceiling).
    weight : (P,) float64
        Its edge pixels.
    frame : (P,) int64
        Its frame's index, in ``[0, frames)``.
    tol : (P,) float64
        The offset tolerance of the piece joining a group.
    frames : int
    group : (P,) int64
        Set to each piece's group, numbered in the order the groups start.
    out : (P, 5) float64
        Row g set for every group g: the sum of its weights, of its weights times offsets,
        its offset (their ratio, as updated piece by piece), its lo and hi (the union).

    Returns
    -------
    int
        The number of groups.
    """
    P = offset.shape[0]
    has = np.zeros((P, frames), np.bool_)
    g_axis = np.empty(P, np.int64)
    g_ceiling = np.empty(P, np.bool_)
    G = 0
    for p in range(P):
        x, k = offset[p], frame[p]
        best = -1
        for g in range(G):
            if g_axis[g] != axis[p] or g_ceiling[g] != ceiling[p] or has[g, k]:
                continue
            gap = abs(out[g, 2] - x)
            if out[g, 2] * x > 0 and gap < tol[p]:
                if best < 0 or gap < abs(out[best, 2] - x):
                    best = g
        if best < 0:
            g_axis[G], g_ceiling[G] = axis[p], ceiling[p]
            out[G, 0] = weight[p]
            out[G, 1] = weight[p] * x
            out[G, 2] = x
            out[G, 3], out[G, 4] = lo[p], hi[p]
            has[G, k] = True
            group[p] = G
            G += 1
            continue
        has[best, k] = True
        group[p] = best
        out[best, 0] += weight[p]
        out[best, 1] += weight[p] * x
        out[best, 2] = out[best, 1] / out[best, 0]
        # min and max as Python's: the first argument on a tie (the sign of a zero kept)
        if lo[p] < out[best, 3]:
            out[best, 3] = lo[p]
        if hi[p] > out[best, 4]:
            out[best, 4] = hi[p]
    return G
