"""numba kernel of the LIS (:mod:`pipeline.lis`): the histograms with soft (interpolated) bins.

Each edge point's weight is shared linearly between the two sectors of azimuth whose centres
are nearest (circular) and the two rings of elevation whose centres are nearest: bilinear
interpolation on the (azimuth, elevation) grid, the spatial part of SIFT's trilinear
interpolation (Lowe, IJCV 2004, section 6.1). The weight a point inside the band would give to
a ring beyond the band's edge rings is given to the edge ring (clamped), so every point inside
the band adds exactly 1 and the histograms keep :func:`pipeline.lis.describe`'s normalisation
(the edges inside the band). The inputs are checked by :func:`pipeline.lis.describe`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _soft_histogram(el, ang, kind, inside, r0, r1, n, theta):
    """(3 * 4n * n,) float64 the soft-binned edge counts of the points ``inside`` the band.

    ``el``, ``ang`` (P,) float64 the points' elevation and azimuth, radians; ``kind`` (P,) int64
    0 vertical, 1 horizontal, 2 non-aligned; ``inside`` (P,) bool the points in the band
    ``[r0, r1]`` (radians, ``r0 < r1``); ``n`` the rings (sectors ``4 n``); ``theta`` the
    rotation reference, radians (sector 0 starts there). Bin ``kind * 4n * n + sector * n +
    ring`` (the layout of :mod:`pipeline.lis`)."""
    S = 4 * n
    bins = S * n
    hist = np.zeros(3 * bins)
    sector_scale = S / (2.0 * math.pi)
    ring_scale = n / (r1 - r0)
    for p in range(el.shape[0]):
        if not inside[p]:
            continue
        # continuous coordinates of the point, the bins' centres at integers
        x = (ang[p] - theta) * sector_scale - 0.5
        y = (el[p] - r0) * ring_scale - 0.5
        x0 = math.floor(x)
        y0 = math.floor(y)
        fx = x - x0
        fy = y - y0
        sa = int(x0) % S
        sb = (sa + 1) % S
        ra = int(y0)
        rb = ra + 1
        if ra < 0:  # below the lowest ring's centre: all its ring weight in ring 0
            ra = 0
        if rb > n - 1:  # above the highest ring's centre: all in ring n - 1
            rb = n - 1
        if ra > n - 1:
            ra = n - 1
        base = kind[p] * bins
        hist[base + sa * n + ra] += (1.0 - fx) * (1.0 - fy)
        hist[base + sa * n + rb] += (1.0 - fx) * fy
        hist[base + sb * n + ra] += fx * (1.0 - fy)
        hist[base + sb * n + rb] += fx * fy
    return hist
