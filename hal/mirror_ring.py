"""The useful ring of a catadioptric image, estimated from the image alone.

A catadioptric image shows the scene only on a ring: outside ``r_max`` the mirror ends (its
support, a housing, or nothing), inside ``r_min`` the camera sees its own reflection (a dark-ish
disc). Both boundaries, and the rims of a housing around the mirror, are circles about the
mirror's axis; a checkerboard, a bag or a window in the scene is not. Real images cut the mirror
with the frame (the indoor image of ``shared/data`` loses its top and bottom) and surround it with
housings darker or brighter than the mirror's edge (the outdoor one: a silver rim, a black ring,
then daylight). The estimator therefore relies on edges whose gradient points along the radius,
of either sign, never on a dark border, and it works in polar coordinates about the centre:

1. **Centre by gradient voting** (the first stage of the gradient Hough transform, Ballard 1981,
   on a copy of ~360 px): every strong edge pixel votes along its gradient line, both ways, with
   its gradient magnitude as weight (a rim's step outweighs texture and sensor noise); all
   circles about the axis vote for one point, straight edges smear theirs along lines. The peak
   of the smoothed accumulator is the first centre (``peak_ratio``: its height over the
   accumulator's mean, reported only: a panorama's sinusoid lines reach 4.8x, a real mirror cut
   on three sides 5.9x). With a calibration's principal point as prior (``prior=``) the
   accumulator is weighted by a Gaussian about it.
2. **Radius: the circle where the scene ends.** About that centre, on each of ``n_rays`` rays,
   the strong radial edges (gradient magnitude above the image's own ``edge_percentile``, within
   ``radial_cos`` of the radius) of each sign; a radius's *coverage* is the share of the rays on
   which the circle is inside the image that carry such an edge at it. Coverage peaks are circles
   about the axis: the mirror's rim, a housing's rims outside it, circular things of the scene
   (a plaza around the mast) inside. The rim is the one the scene ends at: beyond it the housing
   is turned (circularly symmetric), its gradients radial, so the tangential gradient beyond the
   rim is a fraction of that inside (``texture_band``), while a scene circle has scene on both
   sides and a housing rim housing on both. Each peak is scored ``coverage x (1 - outside /
   inside)``; ``r_max`` is the innermost peak scoring at least ``strong_fraction`` of the best (a
   housing's rim can be a cleaner circle than the mirror's edge that the scene interrupts), and
   its sign (mirror brighter or darker than its surround) the rim's polarity.
3. **Robust circle fit**: on each ray the sharpest step of that polarity near the circle
   (sub-pixel; rays cut by the frame drop out), RANSAC (3-point samples, seeded) to drop rays
   where the scene hides the edge, then a Tukey-weighted (IRLS) geometric fit of centre and
   ``r_max``; repeated about the new centre until it settles.
4. **Score** (``confidence``), on the part of the fitted circle inside the frame, the product of
   three shares in 0..1: how much of the visible arc carries a radial edge (the rays with a strong
   step, the image's ``edge_percentile`` again, within ``ransac_tolerance`` of the circle), the
   consistency of its contrast (of those, the share of the rim's polarity: a mirror's rim keeps
   one contrast where the scene does not hide it, a circle fitted to a photograph's edges picks
   up both), and how much the texture drops across it (step 2: the scene ends at a rim, not at a
   door frame). ``coverage`` is the first share, ``texture_drop`` the third. Measured: real
   mirrors (2 cameras, cut on 1-3 sides, bright housings, 2 sizes) 0.43-1.00, the 24 real
   photographs of ``shared/data`` (panoramas, RGB-D frames; 2 sizes) 0.00-0.23. An image is
   refused (:class:`NoMirrorError`, a ``ValueError``, "no mirror") below ``min_confidence``, when
   less than ``min_visible`` of the circle is in the frame (an arc that short does not fix a
   centre: its score is 0), or when no camera reflection is found inside.
5. ``r_min``: the strongest dark-to-bright circular step (median over rays of the radial step)
   between 10 % and 80 % of ``r_max`` about the same centre (a camera's reflection covers 40-46 %
   of its mirror in the real images; the bound keeps the lens's dark pupil from being taken).

Every length is a fraction of the radius or of the image's shorter side, every strength a
percentile of the image's own gradients, every direction an angle; pixel floors (a 1-px blur,
a 1.5-px inlier band) are where sampling, not the scene, sets the limit. The centre is the
mirror's; the reflection of a slightly tilted camera is not exactly concentric, and then ``r_min``
is where its boundary is on most rays. A calibration's principal point is the optical axis, which
can sit ~10 px from the mirror's centre on real rigs.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass

import numpy as np

from hal.calibration import MirrorRing
from hal.image_file import decode_quietly

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RingSettings:
    """Tunables of :func:`estimate_mirror_ring` (fractions of a radius unless said otherwise)."""

    n_rays: int = 720  #: rays of the polar sampling (0.5 degree apart)
    vote_size: float = 360.0  #: shorter side (px) of the copy the centre is voted on (a budget)
    vote_edges: int = 6000  #: strong edge pixels that vote (random subset, seeded)
    vote_percentile: float = 90.0  #: gradient magnitude percentile of a voting edge pixel
    prior_sigma: float = 0.05  #: of the shorter image side: Gaussian width of a centre prior
    edge_percentile: float = 85.0  #: gradient magnitude percentile of a strong edge
    radial_cos: float = 0.9  #: |cos| between gradient and radius of a radial edge (26 degrees)
    r_max_from: float = 0.30  #: r_max beyond this fraction of half the shorter image side
    texture_band: tuple[float, float] = (0.03, 0.10)  #: the rim test's windows each side of it
    strong_fraction: float = 0.75  #: of the best rim score, for the innermost-peak rule
    step_window: float = 0.04  #: w of the circular-step profile, fraction of r_max
    r_min_range: tuple[float, float] = (0.10, 0.80)  #: r_min search range, fraction of r_max
    edge_band: float = 0.04  #: per-ray edge search half-width around the circle, fraction
    ransac_iterations: int = 300
    ransac_tolerance: float = 0.006  #: inlier distance, fraction of the radius (>= 1.5 px)
    min_visible: float = 0.2  #: share of the circle in the frame below which it is refused
    min_confidence: float = 0.25  #: score (module doc, step 4) below which it is refused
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
        The score (0..1, module doc step 4): edge share x contrast consistency x texture drop,
        on the part of the r_max circle inside the image.
    coverage : float
        Share of the visible rays with a strong radial edge (of either contrast) on the circle.
    visible : float
        Share (0..1) of the r_max circle inside the image (less than 1 when the frame cuts it).
    texture_drop : float
        ``1 - outside / inside`` (0..1) of the tangential gradient just outside and inside the
        rim: the scene ends there (module doc step 2).
    polarity : int
        +1: the mirror's edge is brighter than what surrounds it; -1: darker (a bright housing).
    peak_ratio : float
        Height of the centre vote over the accumulator's mean (concentric circles: high).
    """

    mirror: MirrorRing
    confidence: float
    coverage: float
    visible: float
    texture_drop: float
    polarity: int
    peak_ratio: float

    @property
    def center(self) -> tuple[float, float]:
        return self.mirror.center

    @property
    def radius(self) -> tuple[float, float]:
        return self.mirror.radius

    def to_dict(self) -> dict:
        """``{"mirror", "confidence", "coverage", "visible", "texture_drop", "polarity", ...}``."""
        return {
            "mirror": self.mirror.to_dict(),
            "confidence": round(self.confidence, 3),
            "coverage": round(self.coverage, 3),
            "visible": round(self.visible, 3),
            "texture_drop": round(self.texture_drop, 3),
            "polarity": self.polarity,
            "peak_ratio": round(self.peak_ratio, 2),
        }


class NoMirrorError(ValueError):
    """No mirror ring in the image (one line saying why).

    Attributes
    ----------
    confidence : float
        The score (module doc step 4) of the best circle found, 0 when none could be fitted: what
        separates a refused photograph from an accepted mirror.
    """

    def __init__(self, message: str, confidence: float = 0.0) -> None:
        super().__init__(message)
        self.confidence = float(confidence)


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
    # imdecode does not print imread's "can't open/read file" warning
    image = decode_quietly(data, cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ValueError(f"{name}: not a readable image (expected a file OpenCV can decode)")
    return np.ascontiguousarray(image)


def _polar(image: np.ndarray, center: tuple[float, float], r_end: int, n_rays: int) -> np.ndarray:
    """Bilinear samples on ``n_rays`` rays at radii 0..r_end-1: (n_rays, r_end) float32, NaN
    outside the image."""
    import cv2

    theta = _ray_angles(n_rays)
    r = np.arange(r_end, dtype=np.float32)
    map_x = (center[0] + np.cos(theta)[:, None] * r[None, :]).astype(np.float32)
    map_y = (center[1] + np.sin(theta)[:, None] * r[None, :]).astype(np.float32)
    return cv2.remap(
        image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan
    )


def _ray_angles(n_rays: int) -> np.ndarray:
    """(n_rays,) float32 radians, the rays of :func:`_polar`."""
    return np.linspace(0.0, 2.0 * np.pi, n_rays, endpoint=False, dtype=np.float32)


def _radial_tangential(grads, center, r_end: int, n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """The image gradient about ``center`` in polar samples: (radial, |tangential|), each
    (n_rays, r_end) float32, NaN outside the image. Radial > 0: brighter outward."""
    gx, gy, _ = grads
    px, py = _polar(gx, center, r_end, n_rays), _polar(gy, center, r_end, n_rays)
    theta = _ray_angles(n_rays)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return px * c + py * s, np.abs(py * c - px * s)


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


def _edge_points(radial: np.ndarray, r_guess: float, band: float, polarity: int, tau: float):
    """Per ray, the strong step of ``polarity`` nearest ``r_guess`` within ``+- band``.

    ``radial`` is :func:`_radial_tangential`'s first array; a step is a local maximum of the
    gradient along the radius (sign of ``polarity`` made positive) of at least ``tau``: the
    nearest, not the sharpest, so that a sharper scene edge beside the rim does not pull the fit.
    Returns ``(rays, radii, visible)``: the rays with such a step (int), its radius there
    (sub-pixel, px), and the number of rays whose whole band is inside the image."""
    lo = max(1, int(r_guess - band))
    hi = min(radial.shape[1] - 1, int(math.ceil(r_guess + band)) + 1)
    empty = np.empty(0)
    if hi - lo < 3:
        return empty.astype(np.int64), empty, 0
    seg = -polarity * radial[:, lo - 1 : hi + 1]  # +1: bright inside, the step goes down outward
    inside = np.isfinite(seg).all(axis=1)
    d = seg[inside]
    mid = d[:, 1:-1]
    peak = (mid >= d[:, :-2]) & (mid > d[:, 2:]) & (mid >= tau)
    dist = np.where(peak, np.abs(lo + np.arange(mid.shape[1]) - r_guess)[None, :], np.inf)
    k = np.argmin(dist, axis=1)
    has = np.isfinite(dist[np.arange(len(k)), k])
    rays = np.flatnonzero(inside)[has]
    k = k[has]
    dm, d0, dp = (d[has][np.arange(len(k)), k + i] for i in (0, 1, 2))
    denom = dm - 2 * d0 + dp
    with np.errstate(all="ignore"):  # vertex of the parabola through the peak and its neighbours
        offset = np.where(denom < 0, 0.5 * (dm - dp) / denom, 0.0)
    return rays, lo + k + np.clip(offset, -0.5, 0.5), int(inside.sum())


def _to_xy(center, rays: np.ndarray, radii: np.ndarray, n_rays: int) -> np.ndarray:
    theta = 2.0 * np.pi * rays / n_rays
    return np.stack([center[0] + radii * np.cos(theta), center[1] + radii * np.sin(theta)], axis=1)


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
        raise NoMirrorError("no mirror in the image: too few edges (expected a catadioptric image)")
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


def _peaks(cover: np.ndarray, k: np.ndarray) -> list[int]:
    """Radii (indices) of the local maxima of ``cover`` > 0, at least ``2 k`` apart (the
    stronger kept): one per circle, though its edge spreads over ``+- k``."""
    interior = np.zeros(len(cover), bool)
    interior[1:-1] = (cover[1:-1] >= cover[:-2]) & (cover[1:-1] >= cover[2:]) & (cover[1:-1] > 0)
    kept: list[int] = []
    for j in sorted(np.flatnonzero(interior), key=lambda i: -cover[i]):
        if all(abs(j - i) > 2 * k[j] for i in kept):
            kept.append(int(j))
    return kept


def _texture_drop(tang: np.ndarray, j: int, cfg: RingSettings) -> float:
    """``1 - outside / inside`` of the median (over rays) tangential gradient in the windows
    ``texture_band`` inside and outside radius ``j`` (0 when no ray holds both windows)."""
    b0, b1 = cfg.texture_band
    inside = tang[:, int(j * (1.0 - b1)) : max(int(j * (1.0 - b1)) + 1, int(j * (1.0 - b0)))]
    lo = int(math.ceil(j * (1.0 + b0)))
    outside = tang[:, lo : max(lo + 1, int(math.ceil(j * (1.0 + b1))))]
    if outside.shape[1] == 0:
        return 0.0
    ok = np.isfinite(inside).all(axis=1) & np.isfinite(outside).all(axis=1)
    if not ok.any():
        return 0.0
    t_in = float(np.median(inside[ok].mean(axis=1)))
    t_out = float(np.median(outside[ok].mean(axis=1)))
    return max(0.0, 1.0 - t_out / t_in) if t_in > 0 else 0.0


def _outer_radius(grads, tau: float, shape, center, cfg: RingSettings) -> tuple[float, int]:
    """``(r_max, polarity)``: the circle the scene ends at (step 2 of the module doc)."""
    h, w = shape
    r_end = _r_end(center, w, h)
    radial, tang = _radial_tangential(grads, center, r_end, cfg.n_rays)
    finite = np.isfinite(radial)
    with np.errstate(invalid="ignore"):  # NaN outside the image compares False
        mag = np.hypot(radial, tang)
        strong = (mag >= tau) & (np.abs(radial) >= cfg.radial_cos * mag)
    n_vis = finite.sum(axis=0)
    j = np.arange(r_end)
    k = np.maximum(1, np.rint(cfg.ransac_tolerance * j)).astype(np.int64)  # centre still coarse
    lo, hi = np.clip(j - 2 * k, 0, r_end), np.clip(j + 2 * k + 1, 0, r_end)
    usable = (n_vis >= cfg.min_visible * cfg.n_rays) & (j >= cfg.r_max_from * min(h, w) / 2.0)
    found: list[tuple[float, float, int, int]] = []  # (rim score, coverage, radius, polarity)
    for polarity in (1, -1):
        hit = strong & (polarity * radial < 0)  # +1: brighter inside, the step goes down outward
        csum = np.zeros((cfg.n_rays, r_end + 1), np.int32)
        np.cumsum(hit, axis=1, out=csum[:, 1:])
        near = (csum[:, hi] - csum[:, lo]) > 0
        cover = np.where(usable, (near & finite).sum(axis=0) / np.maximum(n_vis, 1), 0.0)
        for r in _peaks(cover, k):
            found.append((cover[r] * _texture_drop(tang, r, cfg), float(cover[r]), r, polarity))
    if not found:
        raise NoMirrorError("no mirror in the image: no circular edge about the voted centre")
    best = max(f[0] for f in found)
    if best > 0:
        rims = [f for f in found if f[0] >= cfg.strong_fraction * best]
        _, _, r, polarity = min(rims, key=lambda f: f[2])
    else:  # nowhere does the scene end: the best circle, for its score
        _, _, r, polarity = max(found, key=lambda f: f[1])
    log.debug("ring: %d circle candidates, r_max %d polarity %+d", len(found), r, polarity)
    return float(r), polarity


def _score(grads, tau: float, shape, center, r: float, polarity: int, cfg: RingSettings):
    """``(confidence, coverage, visible, texture_drop)`` of the circle (module doc, step 4)."""
    h, w = shape
    radial, tang = _radial_tangential(grads, center, _r_end(center, w, h), cfg.n_rays)
    tol = max(1.5, cfg.ransac_tolerance * r)
    rays, rad, n_vis = _edge_points(radial, r, tol, polarity, tau)
    visible = n_vis / cfg.n_rays
    if visible < cfg.min_visible:  # an arc this short fixes no circle: nothing to score
        return 0.0, 0.0, visible, 0.0
    same = np.zeros(cfg.n_rays, bool)
    same[rays[np.abs(rad - r) < tol]] = True
    rays2, rad2, _ = _edge_points(radial, r, tol, -polarity, tau)
    other = np.zeros(cfg.n_rays, bool)
    other[rays2[np.abs(rad2 - r) < tol]] = True
    n_same, n_either = int(same.sum()), int((same | other).sum())
    consistency = n_same / n_either if n_either else 0.0
    drop = _texture_drop(tang, int(round(r)), cfg)
    return n_same / n_vis * consistency * drop, n_either / n_vis, visible, drop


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
        The ring (``.mirror``, also ``.center``, ``.radius``) and its score ``confidence``.

    Raises
    ------
    ValueError
        Not a 2-D image of at least 32x32.
    NoMirrorError
        (a ``ValueError``) No mirror in it (module doc: when an image is refused); its
        ``confidence`` is the best circle's score.
    """
    import cv2

    cfg = settings or RingSettings()
    img = np.asarray(image)
    if img.ndim != 2 or min(img.shape) < 32:
        raise ValueError(f"expected a 2-D grayscale image of at least 32x32, got {img.shape}")
    h, w = img.shape
    img = img.astype(np.float32)
    center, ratio = _vote_centre(img, prior, cfg)
    sigma = max(1.0, min(h, w) / 500.0)  # ~2 px at 1080 rows: JPEG blocks and sensor noise
    g = cv2.GaussianBlur(img, (0, 0), sigma)
    fine = _gradients(img, sigma)
    coarse = _gradients(img, 2.0 * sigma)  # smoother: a noisy housing must not outnumber the rim
    tau_fine = float(np.percentile(fine[2], cfg.edge_percentile))
    tau_coarse = float(np.percentile(coarse[2], cfg.edge_percentile))
    r_max, polarity = _outer_radius(coarse, tau_coarse, (h, w), center, cfg)
    for _ in range(cfg.max_refinements):
        radial, _ = _radial_tangential(fine, center, _r_end(center, w, h), cfg.n_rays)
        band = max(3.0, cfg.edge_band * r_max)
        tol = max(1.5, cfg.ransac_tolerance * r_max)
        rays, rad, _ = _edge_points(radial, r_max, band, polarity, tau_fine)
        if len(rays) < 10:
            raise NoMirrorError("no mirror in the image: its edge is on too few rays to fit")
        pts = _to_xy(center, rays, rad, cfg.n_rays)
        start = _ransac_circle(pts, tol, (*center, r_max), band, cfg)
        if start is None:
            raise NoMirrorError("no mirror in the image: no circle through its edge points")
        cx, cy, r = _irls_circle(pts, start, tol)
        if not (math.isfinite(cx + cy + r) and r > 0):
            raise NoMirrorError("no mirror in the image: the edge fit diverged")
        moved = math.hypot(cx - center[0], cy - center[1])
        center, r_max = (cx, cy), r
        log.debug("ring: centre %.2f %.2f r_max %.2f moved %.2f", cx, cy, r, moved)
        if moved < 0.1 * tol:
            break
    confidence, coverage, visible, drop = _score(
        fine, tau_fine, (h, w), center, r_max, polarity, cfg
    )
    if visible < cfg.min_visible:
        raise NoMirrorError(
            f"no mirror in the image: only {visible:.0%} of its circle is in the frame "
            f"(expected >= {cfg.min_visible:.0%})"
        )
    if confidence < cfg.min_confidence:
        raise NoMirrorError(
            f"no mirror in the image: its best circle scores {confidence:.2f} (a radial edge on "
            f"{coverage:.0%} of its visible arc, the texture {drop:.0%} lower outside it; "
            f"expected >= {cfg.min_confidence:g})",
            confidence,
        )
    try:
        r_min = _inner_radius(g, center, r_max, cfg)
    except NoMirrorError as exc:
        raise NoMirrorError(str(exc), confidence) from None
    mirror = MirrorRing((float(center[0]), float(center[1])), (r_min, float(r_max)))
    return RingEstimate(mirror, confidence, coverage, visible, drop, polarity, ratio)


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
        raise NoMirrorError(
            "no mirror in the image: no camera reflection (dark disc) inside the circle"
        )
    k = lo + int(np.nanargmax(candidates))
    a, b, c = profile[k - 1], profile[k], profile[k + 1]
    curvature = a - 2.0 * b + c
    offset = 0.5 * (a - c) / curvature if curvature < 0 else 0.0  # parabola through the peak
    return float(k + np.clip(offset, -0.5, 0.5))


__all__ = ["NoMirrorError", "RingEstimate", "RingSettings", "estimate_mirror_ring", "read_gray"]
