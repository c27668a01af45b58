"""numba kernels of the interest points: the strongest corners first, each far enough from the
stronger ones kept (see :func:`pipeline.features.detect`); the box detector's response around
its corners, for their sub-pixel peaks (:func:`pipeline.features.detect_subpixel`)."""

from __future__ import annotations

import numpy as np
from numba import njit

#: corners kept per grid cell of the spread test (a cell is min_distance wide, so it holds at
#: most a handful of corners at least min_distance apart; more only for min_distance < 1 px)
CELL_CAPACITY = 16


@njit(cache=True, nogil=True)
def _spread(us, vs, min_distance, n_max, height, width, keep):
    """Greedy spatial spread: walk the candidates in the given order (strongest first) and keep
    each one farther than ``min_distance`` px from every candidate kept before it, until
    ``n_max`` are kept. A grid of ``max(min_distance, 1)`` px cells holds the kept ones, so a
    candidate is compared with the 3x3 cells around its own only.

    us, vs (K,) float64 pixel columns / rows; keep (K,) int64 out: the indices kept, in order.
    Returns how many were written.
    """
    cell = max(min_distance, 1.0)
    gw = int(width / cell) + 1
    gh = int(height / cell) + 1
    count = np.zeros((gh, gw), dtype=np.int64)
    store = np.zeros((gh, gw, CELL_CAPACITY), dtype=np.int64)
    md2 = min_distance * min_distance
    m = 0
    for k in range(us.shape[0]):
        if m >= n_max:
            break
        u = us[k]
        v = vs[k]
        gx = int(u / cell)
        gy = int(v / cell)
        free = True
        for yy in range(max(gy - 1, 0), min(gy + 2, gh)):
            for xx in range(max(gx - 1, 0), min(gx + 2, gw)):
                for q in range(count[yy, xx]):
                    o = store[yy, xx, q]
                    du = us[o] - u
                    dv = vs[o] - v
                    if du * du + dv * dv < md2:
                        free = False
                        break
                if not free:
                    break
            if not free:
                break
        if not free:
            continue
        keep[m] = k
        m += 1
        if count[gy, gx] < CELL_CAPACITY:
            store[gy, gx, count[gy, gx]] = k
            count[gy, gx] += 1
    return m


@njit(cache=True, nogil=True)
def _reflect(i, n):
    """Index ``i`` reflected into [0, n) without repeating the edge (BORDER_REFLECT_101)."""
    if i < 0:
        i = -i
    if i >= n:
        i = 2 * n - 2 - i
    return min(max(i, 0), n - 1)


@njit(cache=True, nogil=True)
def _box_harris_3x3(image, pts, block, k, out):
    """The box Harris response (OpenCV's ``cornerHarris``: 3x3 Sobel, the structure tensor
    summed over ``block`` x ``block``, ``det - k trace^2``; unscaled Sobel, which moves no peak)
    at whole-pixel corners and their 8 neighbours, from the pixels around each corner only.

    Parameters
    ----------
    image : (H, W) uint8
    pts : (N, 2) int64 ``[u, v]`` whole-pixel corners inside the image.
    block : odd int >= 3, the structure tensor's neighbourhood.
    k : Harris' k.
    out : (N, 3, 3) float64, filled with the response at rows v - 1..v + 1, columns
        u - 1..u + 1 (borders reflected, BORDER_REFLECT_101 as OpenCV's default).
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
                out[n, dy, dx] = sxx * syy - sxy * sxy - k * tr * tr
