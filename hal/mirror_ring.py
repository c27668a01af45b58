"""The useful ring of a catadioptric image, estimated from the image alone.

A catadioptric image shows the scene only on a ring: outside ``r_max`` the mirror ends (its
support, a housing, or nothing), inside ``r_min`` the camera sees its own reflection (a dark-ish
disc). Both boundaries, and the rims of a housing around the mirror, are circles about the
mirror's axis; a checkerboard, a bag or a window in the scene is not. Real images cut the mirror
with the frame (the indoor image of ``shared/data`` loses its top and bottom) and surround it with
bright housings (the outdoor one). The estimator therefore relies on edges whose gradient points
along the radius, never on a dark border:

1. **Centre by gradient voting** (the first stage of the gradient Hough transform, on a copy of
   ~360 px): every strong edge pixel votes along its gradient line, both ways, with its gradient
   magnitude as weight (a rim's step outweighs texture and sensor noise); all circles about the
   axis vote for one point, straight edges smear theirs along lines. The peak of the smoothed
   accumulator is the first centre; its height over the accumulator's mean (``peak_ratio``) says
   whether the image has concentric circles at all. With a calibration's principal point as
   prior (``prior=``) the accumulator is weighted by a Gaussian about it.
2. **Radius by angular coverage**: about that centre, the edge pixels (gradients of a copy
   smoothed twice as much as the fit's, so that a noisy housing does not outnumber the rim) whose
   gradient points inward
   (bright inside, dark outside) and within ``radial_cos`` of the radius are binned by radius and
   angle; a radius's *coverage* is the share of the angles where that circle is inside the image
   that have such an edge. A housing's rims are circles outside the mirror, so ``r_max`` is the
   innermost coverage peak beyond ``r_max_from`` that is at least ``strong_fraction`` of the best
   one (a housing rim can be a cleaner circle than the mirror edge that the scene interrupts).
3. **Robust circle fit**: on each ray the sharpest bright-to-dark point near that circle (sub-pixel;
   rays cut by the frame drop out), RANSAC (3-point samples, seeded) to drop rays where the scene
   hides the edge, then a Tukey-weighted (IRLS) geometric fit of centre and ``r_max``; repeated
   about the new centre until it moves < 0.5 px.
4. ``r_min``: the strongest dark-to-bright circular step (median over rays of the radial step)
   between 10 % and 80 % of ``r_max`` about the same centre (a camera's reflection covers 40-46 %
   of its mirror in the real images; the bound keeps the lens's dark pupil from being taken).

``confidence`` is the share of the rays on which the circle is inside the image that agree with the
fitted edge (inliers of step 3). An image is refused (``ValueError``, "no mirror") when its
votes have no peak (a perspective photograph: ratio <= 3 on the RGB-D frames of ``shared/data``,
>= 7 on the catadioptric ones and their crops), when no radius has enough coverage, when the
confidence is below ``min_confidence``, or when no camera reflection is found inside.

The centre is the mirror's; the reflection of a slightly tilted camera is not exactly concentric,
and then ``r_min`` is where its boundary is on most rays. A calibration's principal point is the
optical axis, which can sit ~10 px from the mirror's centre on real rigs.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass

import numpy as np

from hal.calibration import MirrorRing

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RingSettings:
    """Tunables of :func:`estimate_mirror_ring` (fractions of a radius unless said otherwise)."""

    n_rays: int = 720  #: rays of the polar sampling and angle bins of the coverage
    vote_size: float = 360.0  #: shorter side (px) of the copy the centre is voted on
    vote_edges: int = 6000  #: strong edge pixels that vote (random subset, seeded)
    vote_percentile: float = 90.0  #: gradient magnitude percentile of a voting edge pixel
    min_peak_ratio: float = 5.0  #: accumulator peak / mean below which there is no mirror
    prior_sigma: float = 0.05  #: of the shorter image side: Gaussian width of a centre prior
    edge_percentile: float = 85.0  #: gradient magnitude percentile of a coverage edge pixel
    radial_cos: float = 0.9  #: |cos| between gradient and radius of a radial edge pixel
    r_max_from: float = 0.30  #: r_max beyond this fraction of half the shorter image side
    min_coverage: float = 0.5  #: of the visible angles, for a circle to be a candidate
    strong_fraction: float = 0.75  #: of the best coverage, for the innermost-peak rule
    step_window: float = 0.04  #: w of the circular-step profile, fraction of r_max
    r_min_range: tuple[float, float] = (0.10, 0.80)  #: r_min search range, fraction of r_max
    edge_band: float = 0.04  #: per-ray edge search half-width around the circle, fraction
    ransac_iterations: int = 300
    ransac_tolerance: float = 0.006  #: inlier distance, fraction of the radius (>= 1.5 px)
    min_confidence: float = 0.3  #: inlier share of the visible rays below which it is refused
    max_refinements: int = 4
    seed: int = 0


@dataclass(frozen=True)
class RingEstimate:
    """A mirror ring found in an image, and how sure the estimator is.

    Attributes
    ----------
    mirror : MirrorRing
        Centre (cx, cy) and radius (r_min, r_max) in pixels of the image given.
    confidence : float
        Share (0..1) of the rays on which the r_max circle lies inside the image whose edge agrees
        with the fit.
    visible : float
        Share (0..1) of the r_max circle inside the image (less than 1 when the frame cuts it).
    peak_ratio : float
        Height of the centre vote over the accumulator's mean (concentric circles: high).
    """

    mirror: MirrorRing
    confidence: float
    visible: float
    peak_ratio: float

    @property
    def center(self) -> tuple[float, float]:
        return self.mirror.center

    @property
    def radius(self) -> tuple[float, float]:
        return self.mirror.radius

    def to_dict(self) -> dict:
        """``{"mirror": {...}, "confidence", "visible", "peak_ratio"}``."""
        return {
            "mirror": self.mirror.to_dict(),
            "confidence": round(self.confidence, 3),
            "visible": round(self.visible, 3),
            "peak_ratio": round(self.peak_ratio, 2),
        }


def read_gray(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an image file as a uint8 (H, W) grayscale array, without OpenCV's log lines.

    Raises
    ------
    ValueError
        No such file, not a file, or not an image OpenCV can decode.
    """
    import cv2

    name = os.fspath(path)
    if not os.path.exists(name):
        raise ValueError(f"{name}: no such file (expected an image)")
    if not os.path.isfile(name):
        raise ValueError(f"{name}: not a file (expected an image)")
    try:
        data = np.fromfile(name, dtype=np.uint8)
    except OSError as exc:
        raise ValueError(f"{name}: cannot be read ({exc.strerror or exc})") from None
    # imdecode does not print imread's "can't open/read file" warning; silence decoder chatter too
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        image = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    finally:
        cv2.utils.logging.setLogLevel(level)
    if image is None:
        raise ValueError(f"{name}: not a readable image (expected a file OpenCV can decode)")
    return np.ascontiguousarray(image)


def _polar(image: np.ndarray, center: tuple[float, float], r_end: int, n_rays: int) -> np.ndarray:
    """Bilinear samples on ``n_rays`` rays at radii 0..r_end-1: (n_rays, r_end) float32, NaN
    outside the image."""
    import cv2

    theta = np.linspace(0.0, 2.0 * np.pi, n_rays, endpoint=False, dtype=np.float32)
    r = np.arange(r_end, dtype=np.float32)
    map_x = (center[0] + np.cos(theta)[:, None] * r[None, :]).astype(np.float32)
    map_y = (center[1] + np.sin(theta)[:, None] * r[None, :]).astype(np.float32)
    return cv2.remap(
        image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan
    )


def _box_means(polar: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Means of ``[r, r + w)`` and ``[r - w, r)`` along each ray (NaN where not all inside)."""
    n, m = polar.shape
    csum = np.concatenate([np.zeros((n, 1)), np.cumsum(polar, axis=1, dtype=np.float64)], axis=1)
    after = np.full((n, m), np.nan)
    before = np.full((n, m), np.nan)
    after[:, : m - w + 1] = (csum[:, w:] - csum[:, : m - w + 1]) / w
    before[:, w:] = (csum[:, w:m] - csum[:, : m - w]) / w
    return after, before


def _step_profile(polar: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-ray step ``after - before`` and its median over the rays that cover it (NaN if few)."""
    after, before = _box_means(polar, w)
    step = after - before
    finite = np.isfinite(step)
    enough = finite.sum(axis=0) >= 0.25 * polar.shape[0]
    profile = np.full(polar.shape[1], np.nan)
    if enough.any():
        with np.errstate(all="ignore"):
            profile[enough] = np.nanmedian(step[:, enough], axis=0)
    return step, profile


def _circle_from_3(p: np.ndarray) -> tuple[float, float, float] | None:
    (x1, y1), (x2, y2), (x3, y3) = p
    d = 2.0 * (x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2))
    if abs(d) < 1e-9:
        return None
    s1, s2, s3 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2, x3 * x3 + y3 * y3
    ux = (s1 * (y2 - y3) + s2 * (y3 - y1) + s3 * (y1 - y2)) / d
    uy = (s1 * (x3 - x2) + s2 * (x1 - x3) + s3 * (x2 - x1)) / d
    return ux, uy, math.hypot(x1 - ux, y1 - uy)


def _edge_points(polar, center, r_guess, band, cfg) -> np.ndarray:
    """Per ray, the sharpest bright-to-dark point within ``r_guess +- band`` (sub-pixel)."""
    lo, hi = max(2, int(r_guess - band)), min(polar.shape[1] - 2, int(r_guess + band))
    if hi - lo < 3:
        return np.empty((0, 2))
    deriv = polar[:, lo + 1 : hi + 1] - polar[:, lo - 1 : hi - 1]  # central difference x 2
    ok = np.isfinite(deriv).all(axis=1)
    if not ok.any():
        return np.empty((0, 2))
    rays = np.flatnonzero(ok)
    d = deriv[rays]
    k = np.argmin(d, axis=1)
    inner = (k > 0) & (k < d.shape[1] - 1)
    kk = np.clip(k, 1, d.shape[1] - 2)
    dm, d0, dp = (
        d[np.arange(len(k)), kk - 1],
        d[np.arange(len(k)), kk],
        d[np.arange(len(k)), kk + 1],
    )
    denom = dm - 2 * d0 + dp
    with np.errstate(all="ignore"):
        offset = np.where(inner & (denom > 0), 0.5 * (dm - dp) / denom, 0.0)
    r = lo + kk + np.clip(offset, -0.5, 0.5)
    theta = 2.0 * np.pi * rays / cfg.n_rays
    return np.stack([center[0] + r * np.cos(theta), center[1] + r * np.sin(theta)], axis=1)


def _r_end(center: tuple[float, float], w: int, h: int) -> int:
    """The largest radius the image holds about ``center`` (to its farthest corner), + 2."""
    far = max(math.hypot(x - center[0], y - center[1]) for x in (0, w - 1) for y in (0, h - 1))
    return int(math.ceil(far)) + 2


def _ransac_circle(pts: np.ndarray, tol: float, near, slack: float, cfg: RingSettings):
    """(cx, cy, r) of the circle most points agree with (3-point samples), or None.

    Only circles within ``slack`` px of ``near`` (cx, cy, r) in centre and radius are tried: on a
    short arc (a mirror cut by the frame) three points also fit circles far from the edge's."""
    rng = np.random.default_rng(cfg.seed)
    best_n, best = -1, None
    for _ in range(cfg.ransac_iterations):
        circle = _circle_from_3(pts[rng.choice(len(pts), 3, replace=False)])
        if circle is None:
            continue
        if (
            math.hypot(circle[0] - near[0], circle[1] - near[1]) > slack
            or abs(circle[2] - near[2]) > slack
        ):
            continue
        n = int(
            (np.abs(np.hypot(pts[:, 0] - circle[0], pts[:, 1] - circle[1]) - circle[2]) < tol).sum()
        )
        if n > best_n:
            best_n, best = n, circle
    return best


def _irls_circle(pts: np.ndarray, start, tol: float, iterations: int = 10):
    """Tukey-weighted geometric circle fit (IRLS, cut-off ``3 tol``) from ``start``: (cx, cy, r)."""
    cx, cy, r = start
    c = 3.0 * tol
    for _ in range(iterations):
        res = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r
        wgt = np.where(np.abs(res) < c, (1.0 - (res / c) ** 2) ** 2, 0.0)
        if (wgt > 0).sum() < 3:
            break
        dx, dy = pts[:, 0] - cx, pts[:, 1] - cy
        dist = np.maximum(np.hypot(dx, dy), 1e-12)
        J = np.stack([-dx / dist, -dy / dist, -np.ones_like(dist)], axis=1)
        sw = np.sqrt(wgt)
        delta, *_ = np.linalg.lstsq(J * sw[:, None], -res * sw, rcond=None)
        cx, cy, r = cx + delta[0], cy + delta[1], r + delta[2]
        if np.abs(delta).max() < 1e-4:
            break
    return float(cx), float(cy), float(r)


def _gradients(img: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import cv2

    g = cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigma)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    return gx, gy, np.hypot(gx, gy)


def _vote_centre(img: np.ndarray, prior, cfg: RingSettings) -> tuple[tuple[float, float], float]:
    """Centre of the concentric circles by gradient-line voting, and the vote's peak ratio."""
    import cv2

    h, w = img.shape
    f = max(1.0, min(h, w) / cfg.vote_size)
    small = cv2.resize(
        img, (max(16, int(w / f)), max(16, int(h / f))), interpolation=cv2.INTER_AREA
    )
    sh, sw = small.shape
    gx, gy, mag = _gradients(small, 1.5)
    ys, xs = np.nonzero(mag > max(1e-3, float(np.percentile(mag, cfg.vote_percentile))))
    if len(xs) < 50:
        raise ValueError("no mirror in the image: too few edges (expected a catadioptric image)")
    if len(xs) > cfg.vote_edges:
        pick = np.random.default_rng(cfg.seed).choice(len(xs), cfg.vote_edges, replace=False)
        xs, ys = xs[pick], ys[pick]
    ux = (gx[ys, xs] / mag[ys, xs]).astype(np.float32)[:, None]
    uy = (gy[ys, xs] / mag[ys, xs]).astype(np.float32)[:, None]
    wts = mag[ys, xs].astype(np.float64)  # a strong step votes more than texture or noise
    xf, yf = xs.astype(np.float32)[:, None], ys.astype(np.float32)[:, None]
    rs = np.arange(int(0.15 * min(sh, sw)), int(0.9 * math.hypot(sh, sw)), dtype=np.float32)
    acc = np.zeros(sh * sw, np.float64)
    for sign in (1.0, -1.0):  # the centre is on the bright or on the dark side
        srs = (sign * rs)[None, :]
        cx = np.rint(xf + ux * srs).astype(np.int32)
        cy = np.rint(yf + uy * srs).astype(np.int32)
        ok = (cx >= 0) & (cx < sw) & (cy >= 0) & (cy < sh)
        rows = np.nonzero(ok)[0]  # the edge pixel of each vote: its weight
        acc += np.bincount((cy * sw + cx)[ok], weights=wts[rows], minlength=sh * sw)
    acc = cv2.GaussianBlur(acc.reshape(sh, sw).astype(np.float32), (0, 0), 2.0)
    ratio = float(acc.max() / max(float(acc.mean()), 1e-12))
    if prior is not None:
        px, py = (prior[0] + 0.5) / f - 0.5, (prior[1] + 0.5) / f - 0.5
        s = cfg.prior_sigma * min(sh, sw)
        yy, xx = np.mgrid[0:sh, 0:sw]
        acc = acc * np.exp(-((xx - px) ** 2 + (yy - py) ** 2) / (2.0 * s * s))
    y, x = divmod(int(np.argmax(acc)), sw)
    return ((x + 0.5) * f - 0.5, (y + 0.5) * f - 0.5), ratio


def _visible_share(h: int, w: int, center, radii: np.ndarray, n: int) -> np.ndarray:
    """Per radius, the share of ``n`` angles where that circle is inside the image (3 px in)."""
    th = 2.0 * np.pi * (np.arange(n) + 0.5) / n
    x = center[0] + np.cos(th)[None, :] * radii[:, None]
    y = center[1] + np.sin(th)[None, :] * radii[:, None]
    return ((x >= 3) & (x < w - 3) & (y >= 3) & (y < h - 3)).mean(axis=1)


def _outer_radius(grads, shape, center, cfg: RingSettings) -> float:
    """The innermost strong bright-to-dark circle about ``center`` (step 2 of the module doc)."""
    gx, gy, mag = grads
    h, w = shape
    ys, xs = np.nonzero(mag > max(1e-3, float(np.percentile(mag, cfg.edge_percentile))))
    dx, dy = xs - center[0], ys - center[1]
    rho = np.maximum(np.hypot(dx, dy), 1e-9)
    cos = (gx[ys, xs] * dx + gy[ys, xs] * dy) / (mag[ys, xs] * rho)
    inward = cos < -cfg.radial_cos  # bright inside, dark outside
    rho, ang = rho[inward], np.arctan2(dy[inward], dx[inward])
    bin_w = max(2.0, min(h, w) / 300.0)
    n_r = int(math.hypot(h, w) / bin_w) + 3
    rb = (rho / bin_w).astype(np.int64)
    ab = ((ang + np.pi) / (2.0 * np.pi) * cfg.n_rays).astype(np.int64) % cfg.n_rays
    hit = np.zeros((n_r, cfg.n_rays), bool)
    hit[rb, ab] = True
    near = hit.copy()  # an edge within one bin of the radius counts
    near[1:] |= hit[:-1]
    near[:-1] |= hit[1:]
    radii = (np.arange(n_r) + 0.5) * bin_w
    vis = _visible_share(h, w, center, radii, 360)
    with np.errstate(all="ignore"):
        cover = np.where(vis > 0.2, near.mean(axis=1) / vis, 0.0)
    cover[: int(cfg.r_max_from * min(h, w) / 2.0 / bin_w)] = 0.0
    best = float(cover.max())
    if best < cfg.min_coverage:
        raise ValueError(
            f"no mirror in the image: no circular edge (best covers {best:.0%} of its circle)"
        )
    peak = np.zeros(n_r, bool)
    peak[1:-1] = (cover[1:-1] >= cover[:-2]) & (cover[1:-1] >= cover[2:])
    strong = np.flatnonzero(peak & (cover >= cfg.strong_fraction * best))
    return float(radii[strong[0]])


def estimate_mirror_ring(
    image: np.ndarray,
    settings: RingSettings | None = None,
    prior: tuple[float, float] | None = None,
) -> RingEstimate:
    """Estimate the mirror ring (centre, r_min, r_max) of a catadioptric image.

    Parameters
    ----------
    image : (H, W) uint8 or float
        Grayscale catadioptric image (the one the calibration is for: same crop). The mirror may
        be cut by the frame and surrounded by a housing of any brightness.
    settings
        Tunables; the defaults suit real and simulated images alike.
    prior : (cx, cy), optional
        A calibration's principal point in this image's pixels: the centre is searched about it
        (Gaussian weight, ``settings.prior_sigma``).

    Returns
    -------
    RingEstimate
        The ring (``.mirror``, also ``.center``, ``.radius``) and its ``confidence``.

    Raises
    ------
    ValueError
        Not a 2-D image, or no mirror in it (module doc: when an image is refused).
    """
    import cv2

    cfg = settings or RingSettings()
    img = np.asarray(image)
    if img.ndim != 2 or min(img.shape) < 32:
        raise ValueError(f"expected a 2-D grayscale image of at least 32x32, got {img.shape}")
    h, w = img.shape
    img = img.astype(np.float32)
    center, ratio = _vote_centre(img, prior, cfg)
    if ratio < cfg.min_peak_ratio:
        raise ValueError(
            f"no mirror in the image: no concentric circles (vote peak {ratio:.1f}x the mean, "
            f"expected >= {cfg.min_peak_ratio:g}x; a perspective photograph?)"
        )
    sigma = max(1.0, min(h, w) / 500.0)
    g = cv2.GaussianBlur(img, (0, 0), sigma)
    grads = _gradients(img, 2.0 * sigma)  # smoother: a noisy housing must not outnumber the rim
    r_max = _outer_radius(grads, (h, w), center, cfg)
    confidence = visible = 0.0
    for _ in range(cfg.max_refinements):
        polar = _polar(g, center, _r_end(center, w, h), cfg.n_rays)
        pts = _edge_points(polar, center, r_max, max(3.0, cfg.edge_band * r_max), cfg)
        if len(pts) < 10:
            raise ValueError("no mirror in the image: its edge is on too few rays to fit a circle")
        tol = max(1.5, cfg.ransac_tolerance * r_max)
        band = max(3.0, cfg.edge_band * r_max)
        start = _ransac_circle(pts, tol, (*center, r_max), band, cfg)
        if start is None:
            raise ValueError("no mirror in the image: no circle through its edge points")
        cx, cy, r = _irls_circle(pts, start, tol)
        if not (math.isfinite(cx + cy + r) and r > 0):
            raise ValueError("no mirror in the image: the edge fit diverged")
        inliers = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r) < tol
        visible = float(_visible_share(h, w, (cx, cy), np.array([r]), cfg.n_rays)[0])
        confidence = min(1.0, inliers.sum() / max(1.0, visible * cfg.n_rays))
        moved = math.hypot(cx - center[0], cy - center[1])
        center, r_max = (cx, cy), r
        log.debug(
            "ring: centre %.2f %.2f r_max %.2f conf %.2f moved %.2f", cx, cy, r, confidence, moved
        )
        if moved < 0.5:
            break
    if confidence < cfg.min_confidence:
        raise ValueError(
            f"no mirror in the image: only {confidence:.0%} of the rays agree on its edge "
            f"(expected >= {cfg.min_confidence:.0%})"
        )
    r_min = _inner_radius(g, center, r_max, cfg)
    return RingEstimate(MirrorRing((float(center[0]), float(center[1])), (r_min, float(r_max))),
                        float(confidence), visible, ratio)  # fmt: skip


def _inner_radius(g: np.ndarray, center, r_max: float, cfg: RingSettings) -> float:
    """The strongest dark-to-bright circular step in ``r_min_range`` of ``r_max`` (sub-pixel)."""
    polar = _polar(g, center, int(r_max) + 2, cfg.n_rays)
    win = max(2, int(round(cfg.step_window * r_max)))
    _, profile = _step_profile(polar, win)
    lo, hi = (int(f * r_max) for f in cfg.r_min_range)
    # peaks only: the tail of a step just outside the range is not a boundary inside it
    peak = np.zeros_like(profile, dtype=bool)
    peak[1:-1] = (profile[1:-1] >= profile[:-2]) & (profile[1:-1] > profile[2:])
    candidates = np.where(peak[lo:hi] & (profile[lo:hi] > 0), profile[lo:hi], np.nan)
    if not np.isfinite(candidates).any():
        raise ValueError(
            "no mirror in the image: no camera reflection (dark disc) inside the circle"
        )
    k = lo + int(np.nanargmax(candidates))
    a, b, c = profile[k - 1], profile[k], profile[k + 1]
    curvature = a - 2.0 * b + c
    offset = 0.5 * (a - c) / curvature if curvature < 0 else 0.0  # parabola through the peak
    return float(k + np.clip(offset, -0.5, 0.5))


__all__ = ["RingEstimate", "RingSettings", "estimate_mirror_ring", "read_gray"]
