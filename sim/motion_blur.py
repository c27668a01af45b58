"""Motion blur of a rendered frame: the scene's light integrated along the camera's path over
the exposure.

A pixel exposed from ``-e/2`` to ``+e/2`` collects the light of every scene point that crosses
it meanwhile. The renderer traces the frame once, at the middle of the exposure; each traced
pixel's scene point (its bearing times its range: the depth the translation's parallax needs)
is projected from the camera's poses at the start and at the end of the exposure, and the
pixel's exposure is the mean of the sharp image along that segment (its image flow; straight,
since a head turns and walks smoothly over 33 ms). That is the velocity-buffer motion blur of
real-time graphics (Potmesil & Chakravarty's image-space blur along each pixel's path, in
its first-order form): exact for a rotation about the centre, whatever the scene; for a
translation it smears each surface by its own parallax, and only an occlusion's edge differs
from a full integration (the hidden surface it uncovers is not traced). Rays to the sky (no
range) move with the rotation alone.

Samples along the segment are spaced at most a pixel apart (at most :data:`MAX_SAMPLES`), and
only traced pixels are averaged: the mirror's rim and the reflection disc do not bleed in.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: most samples along a pixel's path (a 32 px smear: 12 deg at 640 x 480, a fast head turn)
MAX_SAMPLES = 32


def smear(
    image: np.ndarray,
    traced: np.ndarray,
    bearings: np.ndarray,
    ranges: np.ndarray,
    pose: tuple[np.ndarray, np.ndarray],
    start: tuple[np.ndarray, np.ndarray],
    end: tuple[np.ndarray, np.ndarray],
    model,
) -> np.ndarray:
    """The linear image exposed while the camera moved from ``start`` to ``end``.

    Parameters
    ----------
    image : (H, W) float32
        The linear exposure seen from ``pose`` (the middle of the exposure).
    traced : (N,) int64
        Flat indices of the pixels that have a ray.
    bearings : (N, 3) float64
        Their unit bearings, camera frame.
    ranges : (N,) float
        Their distance along the bearing, m; not finite: no surface (the sky), seen by the
        rotation alone.
    pose, start, end
        ``(R_wc (3, 3), t_wc (3,))`` of the middle, the start and the end of the exposure.
    model
        The camera model (``project``) of ``image``.

    Returns
    -------
    (H, W) float32
        The blurred image; pixels without a ray keep ``image``'s values.
    """
    h, w = image.shape
    R, t = pose
    r = np.asarray(ranges, dtype=np.float64)
    far = ~np.isfinite(r)
    world = bearings * np.where(far, 1.0, r)[:, None] @ R.T + t  # the scene points, m
    ends = []
    for R_e, t_e in (start, end):
        seen = (world - t_e) @ R_e  # R_e^T (X - t_e), row-wise
        seen[far] = bearings[far] @ (R_e.T @ R).T  # a direction: the rotation alone
        ends.append(model.project(seen)[0])
    a, b = ends
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    length = np.hypot(*(b - a)[ok].T) if ok.any() else np.zeros(0)
    if length.size == 0 or float(length.max()) < 1.0:
        return image  # under a pixel: the optics' own blur covers it
    n = min(MAX_SAMPLES, math.ceil(float(length.max())))
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    idx = traced[ok]
    a, b = a[ok].astype(np.float32), b[ok].astype(np.float32)
    weight = np.zeros(h * w, np.float32)
    weight[traced] = 1.0  # only traced pixels carry the scene's light
    weight = weight.reshape(h, w)
    lit = np.ascontiguousarray(image * weight, dtype=np.float32)
    total = np.zeros((h, w), np.float32)
    count = np.zeros((h, w), np.float32)
    mu, mv = uu.reshape(-1), vv.reshape(-1)
    for j in range(n):
        s = (j + 0.5) / n
        mu[idx] = a[:, 0] + s * (b[:, 0] - a[:, 0])
        mv[idx] = a[:, 1] + s * (b[:, 1] - a[:, 1])
        total += cv2.remap(lit, uu, vv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        count += cv2.remap(weight, uu, vv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    out = image.copy()
    flat, tot, cnt = out.reshape(-1), total.reshape(-1), count.reshape(-1)
    keep = cnt[idx] > 1e-3  # a path wholly off the traced pixels keeps its own light
    flat[idx[keep]] = tot[idx[keep]] / cnt[idx[keep]]
    return out
