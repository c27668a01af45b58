"""The rig's self-occlusion mask from a recorded walk: what stays put while the helmet moves.

The helmet's own parts in view (the mirror's support rod, cables, the visor) move with the
camera; the scene does not. Over frames taken while the helmet moves, a pixel of the scene sees
many different things, a pixel of the rig the same one. Two temporal statistics of each pixel of
the mirror's ring, over the frames with motion (background subtraction's per-pixel statistics,
Stauffer & Grimson 1999, turned round: here the static part is the foreground):

1. **Gradient persistence** (the Rayleigh test of circular uniformity, Mardia & Jupp 2000,
   section 6.3.1, on the gradient's direction, weighted by its magnitude): with ``g_t`` the
   image gradient at the pixel in kept frame ``t``, ``R = |sum g_t| / sum |g_t|`` and the
   effective count ``N = (sum |g_t|)^2 / sum |g_t|^2``, the statistic ``z = N R^2`` has
   ``P(z > c) ~ exp(-c)`` when the directions are uniform (a scene seen from ever other
   places). A rig's edge keeps its direction (``R ~ 1``, ``z ~ N``) whatever the lighting and
   the camera's gain do. Rig pixel: ``z >= -ln(false_alarm)`` and ``R >= persistence``.
2. **Constancy** (the flat parts of the rig: a rod's uniform body has no gradient to test): the
   temporal standard deviation of the gray level at most ``constancy_sigmas`` times the frames'
   noise (the median absolute horizontal difference of the ring, MAD to sigma), on pixels whose
   mean gradient is small (a flat pixel).

A frame is kept when at least ``motion_share`` of the ring's pixels changed by more than
``change_sigmas`` noise sigmas since the last kept frame (a still helmet gives no evidence, and
slow motion would count one view many times). The rig is what passes either test, closed over
``close_frac`` of ``r_max`` (a rod's edges and its flat body join), without components smaller
than ``min_area`` of the ring (a patch of the scene that stayed by chance), then grown by
``margin_frac`` of ``r_max`` (the rig's blurred, antialiased edge, whose gray level mixes with
the scene's). Only the ring inside the lines' rim margin (:class:`pipeline.lines.BearingTable`:
``max(3 px, 0.02 r_max)``) is tested: the mirror's rim and the camera's reflection stay put too,
and the ring already leaves them out.

Every constant is a probability, a share, a number of the image's own noise sigmas or a fraction
of the ring's radius; the values were chosen on one simulated walk (building 5, not one of the
layout evaluation's) and on the synthetic recordings of the tests (docs/calibrate.md, "The rig's
mask").
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from pipeline.lines import rim_margin_px


@dataclass(frozen=True)
class RigMaskSettings:
    """Tunables of :func:`find_rig_mask` (module doc)."""

    motion_share: float = 0.5  #: share of the ring's pixels that must change for a frame to count
    change_sigmas: float = 3.0  #: a pixel changed: by more than this many noise sigmas
    min_frames: int = 20  #: kept frames needed (the Rayleigh test's N)
    false_alarm: float = 1e-6  #: per-pixel probability of the persistence test on a scene pixel
    persistence: float = 0.7  #: least R = |sum g| / sum |g| of a rig pixel
    constancy_sigmas: float = 3.0  #: a flat rig pixel's temporal std, noise sigmas
    close_frac: float = 0.01  #: closing radius, fraction of r_max
    min_area: float = 0.001  #: least component, share of the ring's pixels
    margin_frac: float = 0.008  #: growth of the rig, fraction of r_max


@dataclass(frozen=True)
class RigMaskResult:
    """What :func:`find_rig_mask` found.

    Attributes
    ----------
    scene : (H, W) bool
        True where the rig does not hide the scene (the file's 255).
    coverage : float
        Share of the ring's pixels (``MirrorRing.mask``) that are the rig's.
    frames : int
        Frames read.
    kept : int
        Frames with motion (the statistics' N).
    components : int
        Connected parts of the rig found.
    noise_sigma : float
        The frames' noise, gray levels.
    """

    scene: np.ndarray
    coverage: float
    frames: int
    kept: int
    components: int
    noise_sigma: float

    def to_dict(self) -> dict:
        return {
            "coverage": round(self.coverage, 5),
            "frames": self.frames,
            "kept": self.kept,
            "components": self.components,
            "noise_sigma": round(self.noise_sigma, 3),
        }


class NotEnoughMotionError(ValueError):
    """Fewer frames with motion than the test needs (one line saying how many)."""


def _noise_sigma(image: np.ndarray, ring: np.ndarray) -> float:
    """Gray-level noise of one frame: the median absolute horizontal difference over the ring,
    MAD to sigma of a difference of two samples (flat surfaces dominate a frame)."""
    d = np.abs(np.diff(image.astype(np.int16), axis=1))[ring[:, 1:] & ring[:, :-1]]
    if d.size == 0:
        return 1.0
    return max(float(np.median(d)) / (0.6745 * math.sqrt(2.0)), 0.5)


def find_rig_mask(
    frames: Iterable[np.ndarray], mirror, settings: RigMaskSettings | None = None
) -> RigMaskResult:
    """The rig's mask from the gray frames of a walk (module doc).

    Parameters
    ----------
    frames
        (H, W) uint8 gray frames of one camera, in time order, while the helmet moves (walking
        and turning the head).
    mirror
        The calibration's :class:`hal.calibration.MirrorRing` (its ``rig_mask`` is ignored).
    settings
        Tunables.

    Raises
    ------
    NotEnoughMotionError
        (a ``ValueError``) Fewer than ``settings.min_frames`` frames with motion.
    ValueError
        A frame that is not 2-D uint8, or not of the first frame's size.
    """
    import cv2

    cfg = settings or RigMaskSettings()
    ring_only = mirror.without_rig_mask()
    r1 = ring_only.radius[1]
    margin = rim_margin_px(r1)
    shape = None
    n_read = n_kept = 0
    last = None
    sigmas: list[float] = []
    for image in frames:
        img = np.asarray(image)
        if img.ndim != 2 or img.dtype != np.uint8:
            raise ValueError(f"frame {n_read}: expected a gray (H, W) uint8 image, got {img.shape}")
        if shape is None:
            shape = img.shape
            ring = ring_only.mask(shape)
            tested = ring_only.mask(shape, margin)
            n_ring = int(ring.sum())
            if n_ring == 0:
                raise ValueError("the mirror ring has no pixel in the frames")
            sum_g = np.zeros((*shape, 2))
            sum_abs = np.zeros(shape)
            sum_sq = np.zeros(shape)
            sum_i = np.zeros(shape)
            sum_i2 = np.zeros(shape)
        elif img.shape != shape:
            raise ValueError(
                f"frame {n_read}: {img.shape[1]}x{img.shape[0]}, the first was "
                f"{shape[1]}x{shape[0]}"
            )
        n_read += 1
        sigma = _noise_sigma(img, ring)
        if last is not None:
            changed = np.abs(img.astype(np.int16) - last)[ring] > cfg.change_sigmas * sigma
            if changed.mean() < cfg.motion_share:
                continue
        last = img.astype(np.int16)
        sigmas.append(sigma)
        f = img.astype(np.float32)
        gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = np.hypot(gx, gy)
        sum_g[..., 0] += gx
        sum_g[..., 1] += gy
        sum_abs += mag
        sum_sq += mag.astype(np.float64) ** 2
        fi = img.astype(np.float64)
        sum_i += fi
        sum_i2 += fi * fi
        n_kept += 1
    if shape is None:
        raise NotEnoughMotionError("no frames (expected a recorded walk)")
    if n_kept < cfg.min_frames:
        raise NotEnoughMotionError(
            f"only {n_kept} of {n_read} frames show motion (expected >= {cfg.min_frames}): "
            "walk and turn the head while recording"
        )
    noise = float(np.median(sigmas))
    with np.errstate(invalid="ignore", divide="ignore"):
        resultant = np.hypot(sum_g[..., 0], sum_g[..., 1])
        R = np.where(sum_abs > 0, resultant / sum_abs, 0.0)
        n_eff = np.where(sum_sq > 0, sum_abs**2 / sum_sq, 0.0)
        z = n_eff * R * R
        mean = sum_i / n_kept
        std = np.sqrt(np.maximum(sum_i2 / n_kept - mean * mean, 0.0))
        mean_grad = resultant / n_kept
    persistent = (z >= -math.log(cfg.false_alarm)) & (R >= cfg.persistence)
    # a flat pixel: its mean gradient (gray levels per pixel) within the noise of a difference
    flat = mean_grad <= noise
    constant = flat & (std <= cfg.constancy_sigmas * noise)
    rig = (persistent | constant) & tested
    rig = _clean(rig, r1, n_ring, cfg)
    n_comp = int(cv2.connectedComponents(rig.astype(np.uint8), connectivity=8)[0]) - 1
    grow = max(1, int(round(cfg.margin_frac * r1)))
    if rig.any():
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
        rig = cv2.dilate(rig.astype(np.uint8), kernel).astype(bool)
    rig = _extend_to_rims(rig, ring, tested, ring_only, margin) & ring
    coverage = float(rig.sum()) / n_ring
    return RigMaskResult(~rig, coverage, n_read, n_kept, n_comp, noise)


def with_rig_mask(calibration, rig_mask: str | None):
    """``calibration`` with ``rig_mask`` (a mask file) as its ``[mirror] rig_mask``; unchanged
    for None or a calibration without a ring (what the evaluations give the simulator's camera:
    a mask that :func:`find_rig_mask` made from a simulated walk, never the simulator's truth)."""
    if rig_mask is None or calibration.mirror is None:
        return calibration
    return calibration.with_mirror(replace(calibration.mirror, rig_mask=rig_mask))


def _extend_to_rims(rig, ring, tested, mirror, margin: float) -> np.ndarray:
    """The rig carried radially across the untested rim bands of the ring: a pixel there is the
    rig's when its radial projection on the tested band's edge is (a rod reaches the rim; the
    odometry's interest points are taken up to it)."""
    band = ring & ~tested
    if not band.any() or not rig.any():
        return rig
    (cx, cy), (r0, r1) = mirror.center, mirror.radius
    v, u = np.nonzero(band)
    du, dv = u - cx, v - cy
    r = np.maximum(np.hypot(du, dv), 1e-9)
    edge = np.where(r < 0.5 * (r0 + r1), r0 + margin + 0.5, r1 - margin - 0.5)
    h, w = rig.shape
    col = np.clip(np.rint(cx + du * edge / r).astype(np.intp), 0, w - 1)
    row = np.clip(np.rint(cy + dv * edge / r).astype(np.intp), 0, h - 1)
    out = rig.copy()
    out[v, u] = rig[row, col]
    return out


def _clean(rig: np.ndarray, r_max: float, n_ring: int, cfg: RigMaskSettings) -> np.ndarray:
    """Close the rig's pixels over ``close_frac`` of ``r_max`` and drop the components smaller
    than ``min_area`` of the ring."""
    import cv2

    if not rig.any():
        return rig
    k = max(1, int(round(cfg.close_frac * r_max)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
    closed = cv2.morphologyEx(rig.astype(np.uint8), cv2.MORPH_CLOSE, kernel)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(closed, connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= cfg.min_area * n_ring
    return keep[labels]


__all__ = [
    "NotEnoughMotionError",
    "RigMaskResult",
    "RigMaskSettings",
    "find_rig_mask",
    "with_rig_mask",
]
