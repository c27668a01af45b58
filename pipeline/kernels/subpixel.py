"""Numba kernel of sub-pixel corner positions: the peak of the Harris response around a corner.

:func:`pipeline.features.detect` returns whole-pixel corners (the matcher reads its windows
without interpolation). A whole pixel is up to half a pixel off the corner, and on soft
(antialiased, defocused) edges the response peak is flat, so which pixel wins shifts as the
corner moves: the odometry's bearings take the sub-pixel peak instead, a parabola through the
response at the corner and its two neighbours along each axis (the response is the detector's
own, ``det - k trace^2`` of the structure tensor summed over ``block`` x ``block`` with 3x3
Sobel gradients, as OpenCV's ``cornerHarris``; its scale does not move the peak).

The Python wrapper that checks inputs is :func:`pipeline.odometry.subpixel_corners`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _reflect(i, n):
    """Index ``i`` reflected into [0, n) without repeating the edge (BORDER_REFLECT_101)."""
    if i < 0:
        i = -i
    if i >= n:
        i = 2 * n - 2 - i
    return min(max(i, 0), n - 1)


@njit(cache=True, nogil=True)
def _harris_peaks(image, pts, block, k, out):
    """Sub-pixel Harris peaks of whole-pixel corners.

    Parameters
    ----------
    image : (H, W) uint8
    pts : (N, 2) int64 ``[u, v]`` whole-pixel corners inside the image.
    block : odd int >= 3, the structure tensor's neighbourhood.
    k : Harris' k.
    out : (N, 2) float64, filled with ``[u, v]`` + the peak's offset (each within +-0.5 px;
        the whole pixel itself where the response is not a peak along an axis).
    """
    h, w = image.shape
    r = block // 2
    m = block + 4  # gradients of the 3x3 responses' blocks: offsets -(r + 2) .. r + 2
    gxx = np.empty((m, m))
    gyy = np.empty((m, m))
    gxy = np.empty((m, m))
    cxx = np.empty(m)
    cyy = np.empty(m)
    cxy = np.empty(m)
    resp = np.empty((3, 3))
    for n in range(pts.shape[0]):
        u0 = pts[n, 0]
        v0 = pts[n, 1]
        for a in range(m):
            y = v0 - r - 2 + a
            ym = _reflect(y - 1, h)
            yc = _reflect(y, h)
            yp = _reflect(y + 1, h)
            for b in range(m):
                x = u0 - r - 2 + b
                xm = _reflect(x - 1, w)
                xc = _reflect(x, w)
                xp = _reflect(x + 1, w)
                gx = (
                    float(image[ym, xp])
                    + 2.0 * float(image[yc, xp])
                    + float(image[yp, xp])
                    - float(image[ym, xm])
                    - 2.0 * float(image[yc, xm])
                    - float(image[yp, xm])
                )
                gy = (
                    float(image[yp, xm])
                    + 2.0 * float(image[yp, xc])
                    + float(image[yp, xp])
                    - float(image[ym, xm])
                    - 2.0 * float(image[ym, xc])
                    - float(image[ym, xp])
                )
                gxx[a, b] = gx * gx
                gyy[a, b] = gy * gy
                gxy[a, b] = gx * gy
        # the 3x3 responses' block sums: column sums over each block's rows, then rows
        for dy in range(3):
            for b in range(m):
                sxx = 0.0
                syy = 0.0
                sxy = 0.0
                for a in range(dy + 1, dy + 1 + block):
                    sxx += gxx[a, b]
                    syy += gyy[a, b]
                    sxy += gxy[a, b]
                cxx[b] = sxx
                cyy[b] = syy
                cxy[b] = sxy
            for dx in range(3):
                sxx = 0.0
                syy = 0.0
                sxy = 0.0
                for b in range(dx + 1, dx + 1 + block):
                    sxx += cxx[b]
                    syy += cyy[b]
                    sxy += cxy[b]
                tr = sxx + syy
                resp[dy, dx] = sxx * syy - sxy * sxy - k * tr * tr
        out[n, 0] = u0 + _peak_offset(resp[1, 0], resp[1, 1], resp[1, 2])
        out[n, 1] = v0 + _peak_offset(resp[0, 1], resp[1, 1], resp[2, 1])


@njit(cache=True, nogil=True)
def _peak_offset(left, centre, right):
    """Offset of the vertex of the parabola through (-1, left), (0, centre), (1, right), within
    +-0.5; 0 where the three are not a peak (curvature not negative)."""
    c = left - 2.0 * centre + right
    if not c < 0.0:
        return 0.0
    d = 0.5 * (left - right) / c
    return min(max(d, -0.5), 0.5)
