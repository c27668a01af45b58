"""Interest points: Harris corners, the N strongest with a spatial spread (seed 000, step 1).

:func:`detect` runs one of two Harris detectors (``HarrisConfig.integration``):

- ``"gaussian"`` (the default: the odometry, the daemon, the matching experiment and
  ``omnihelm match``), the detector as it is usually defined (Harris & Stephens 1988;
  Mikolajczyk & Schmid 2004): gradients at a derivative scale (Gaussian ``derivative_sigma``,
  then a 3x3 Sobel), the structure tensor weighted by a Gaussian of the integration scale
  (``integration_sigma``), the response ``det - k trace^2`` (:func:`harris_response`); then 3x3
  non-maximum suppression, a quality floor relative to the strongest corner, and the strongest
  corners first, each at least ``min_distance`` px from every stronger one kept (the spatial
  spread, :func:`pipeline.kernels.features._spread`);
- ``"box"``, the named alternative the matching experiment compares against (its "box" rows):
  OpenCV's ``goodFeaturesToTrack`` in Harris mode, the same steps with the tensor summed over a
  ``block_size`` square.

Points are whole pixels, so a 9x9 matching window is read without interpolation;
:func:`detect_subpixel` adds each one's sub-pixel peak of the same response (for bearings).
Where a point may lie:

- its whole matching window (``window`` x ``window``) lies inside the image (the border);
- its whole window lies inside ``mask`` (the mask is eroded by the window): with a catadioptric
  image, pass :func:`ring_mask` of the calibration's mirror ring, so no window straddles the
  mirror's rim or the camera's own reflection (those edges make strong, meaningless corners).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from pipeline.kernels import features as _k
from pipeline.tunables import check_ranges, tunable


@dataclass(frozen=True)
class HarrisConfig:
    """Every tunable of the interest points (the odometry's: ``[odometry.harris]``); the
    defaults were chosen on the simulator's 640x480 catadioptric frames.

    Attributes
    ----------
    max_points
        N, the strongest corners kept (the paper had 113 perspective / 196 omnidirectional; 300
        on the simulator's 640x480 frames; more costs matching time, about quadratically).
    quality
        Corners weaker than ``quality`` x the strongest response are dropped (OpenCV's
        ``qualityLevel``; 0.001 keeps weak but real corners of low-contrast indoor walls).
    min_distance
        Spatial spread, px: a corner closer than this to a stronger kept corner is dropped (5 px on
        640x480 frames; scale it with the image).
    integration
        ``"gaussian"`` (default): the structure tensor weighted by a Gaussian
        (``derivative_sigma``, ``integration_sigma``; the standard detector, used by the
        matching experiment and by ``omnihelm match`` unless ``--detector box``). ``"box"``:
        OpenCV's ``goodFeaturesToTrack`` in Harris mode, the tensor summed over a
        ``block_size`` square of 3x3 Sobel gradients (the odometry's detector,
        :class:`pipeline.odometry.OdometryConfig` says why; the matching experiment compares
        it with the Gaussian one; its matching thresholds are
        :data:`pipeline.matching.BOX_THRESHOLD`).
    block_size
        Side of the box, px (odd, >= 3), with ``integration="box"`` (7: the matching
        experiment's box rows).
    derivative_sigma
        Derivative scale, px: the image is smoothed by a Gaussian of this sigma before the 3x3
        Sobel gradients (the detector's own noise filter).
    integration_sigma
        Integration scale, px: the Gaussian that weights the structure tensor around a pixel,
        twice the derivative scale (the usual ratio). A Gaussian, not a box: a box window
        (OpenCV's ``blockSize``) weights its edge pixels as much as its centre, so a gradient
        entering or leaving the box changes the response in steps, and one corner splits into
        peaks 3-5 px apart that swap rank between frames. 1.4 / 2.8 against the 7x7
        box (``omnihelm eval matching``, 8 pairs a cell, buildings 0 and 1, noise 0): frame 1's
        points with no Harris point of frame 2 within 2 px of their true landing 28-31 % ->
        15-18 %; the scales 0.7/1.5, 1/1.5, 1/2, 1/2.5, 1.5/3 and 2/4 px were tried, 1.4/2.8 and
        1.5/3 were the best or within a point of it in every noise-free cell, 1/2 was 1-3
        points lower.
    k
        Harris' k (det - k trace^2), the usual 0.04 (0..0.25).
    window
        Side of the matching window the point must leave room for (9: the paper's 9x9).
    """

    max_points: int = tunable(300, ge=1)
    quality: float = tunable(0.001, gt=0, lt=1)
    min_distance: float = tunable(5.0, ge=0)
    integration: Literal["gaussian", "box"] = "gaussian"
    block_size: int = tunable(7, ge=3, odd=True)
    derivative_sigma: float = tunable(1.4, ge=0)
    integration_sigma: float = tunable(2.8, gt=0)
    k: float = tunable(0.04, gt=0, lt=0.25)
    window: int = tunable(9, ge=1, odd=True)

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.integration not in ("gaussian", "box"):
            raise ValueError(f"integration must be 'gaussian' or 'box', got {self.integration!r}")


def ring_mask(mirror, shape: tuple[int, int]) -> np.ndarray:
    """The pixels of the mirror's useful ring: :meth:`hal.calibration.MirrorRing.mask`.

    Parameters
    ----------
    mirror : hal.calibration.MirrorRing
        ``center`` (cx, cy) and ``radius`` (r_min, r_max), px.
    shape
        ``(height, width)`` of the image.

    Returns
    -------
    (H, W) bool
        True where ``r_min <= |(u, v) - center| <= r_max``.
    """
    return mirror.mask(shape)


def calibration_mask(calibration, shape: tuple[int, int]) -> np.ndarray | None:
    """:func:`ring_mask` of ``calibration.mirror``, or None when the calibration has no ring."""
    if calibration is None or calibration.mirror is None:
        return None
    return calibration.mirror.mask(shape)


def valid_region(shape: tuple[int, int], mask: np.ndarray | None, window: int = 9) -> np.ndarray:
    """Where a point's whole ``window`` x ``window`` neighbourhood lies in the image and the mask.

    Returns
    -------
    (H, W) bool
    """
    h, w = int(shape[0]), int(shape[1])
    half = window // 2
    region = np.zeros((h, w), dtype=bool)
    if h > 2 * half and w > 2 * half:
        region[half : h - half, half : w - half] = True
    if mask is not None:
        kernel = np.ones((window, window), np.uint8)
        # erode with a zero border value: a window must not reach out of the mask
        eroded = cv2.erode(
            mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0
        )
        region &= eroded.astype(bool)
    return region


def harris_response(image: np.ndarray, config: HarrisConfig = HarrisConfig()) -> np.ndarray:
    """The Harris response of a gray image at the scales of ``config``.

    Parameters
    ----------
    image : (H, W) uint8

    Returns
    -------
    (H, W) float32
        ``det(M) - k trace(M)^2`` with M the Gaussian-weighted structure tensor of the
        gradients (gray levels per px, so the response is in (gray/px)^4).
    """
    f = image.astype(np.float32)
    if config.derivative_sigma > 0:
        f = _gaussian(f, config.derivative_sigma)
    # Sobel 3x3 / 8: the central difference with a [1 2 1] / 4 cross smoothing, gray per px
    ix = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    iy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    s = config.integration_sigma
    a = _gaussian(ix * ix, s)
    b = _gaussian(iy * iy, s)
    c = _gaussian(ix * iy, s)
    trace = a + b
    return a * b - c * c - np.float32(config.k) * trace * trace


def _gaussian(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a float32 image, the kernel cut at 2.5 sigma (it keeps 98.8 % of the
    weight and is a third shorter than OpenCV's default of 4 sigma); borders reflected."""
    half = max(1, math.ceil(2.5 * sigma))
    return cv2.GaussianBlur(image, (2 * half + 1, 2 * half + 1), sigma)


@dataclass(frozen=True, eq=False)  # arrays inside: identity, not element-wise, equality
class HarrisRegion:
    """Where a detector's points may lie in the frames of one camera: computed once per mask
    (the window-eroded mask, its bounding box), not per frame. Build it with :meth:`of`.

    Attributes
    ----------
    shape : (int, int)
        ``(height, width)`` of the frames.
    config : HarrisConfig
        The detector it is for (the box's margin is its filters' reach).
    region : (H, W) bool
        :func:`valid_region` of the mask.
    box : (v0, v1, u0, u1) or None
        The region's bounding box grown by the filters' reach, clipped to the image (the
        response inside the region is the same computed on this crop as on the whole frame);
        None when the region is empty.
    crop_mask : (v1 - v0, u1 - u0) uint8 or None
        The region over ``box`` as OpenCV's mask (1 inside).
    """

    shape: tuple[int, int]
    config: HarrisConfig
    region: np.ndarray
    box: tuple[int, int, int, int] | None
    crop_mask: np.ndarray | None

    @classmethod
    def of(
        cls, shape: tuple[int, int], mask: np.ndarray | None, config: HarrisConfig = HarrisConfig()
    ) -> HarrisRegion:
        """The region of frames of ``shape`` (H, W) with ``mask`` ((H, W) bool or None).

        Raises
        ------
        ValueError
            ``mask`` is not a bool array of ``shape``.
        """
        shape = (int(shape[0]), int(shape[1]))
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != shape or mask.dtype != np.bool_:
                raise ValueError(f"mask must be a bool array of shape {shape}")
        region = valid_region(shape, mask, config.window)
        if not region.any():
            return cls(shape, config, region, None, None)
        rows, cols = np.flatnonzero(region.any(axis=1)), np.flatnonzero(region.any(axis=0))
        if config.integration == "box":
            reach = 2 + config.block_size // 2
        else:
            sigmas = (config.derivative_sigma, config.integration_sigma)
            reach = 2 + sum(max(1, math.ceil(2.5 * s)) for s in sigmas)
        v0, v1 = max(int(rows[0]) - reach, 0), min(int(rows[-1]) + reach + 1, shape[0])
        u0, u1 = max(int(cols[0]) - reach, 0), min(int(cols[-1]) + reach + 1, shape[1])
        crop = np.ascontiguousarray(region[v0:v1, u0:u1].astype(np.uint8))
        return cls(shape, config, region, (v0, v1, u0, u1), crop)


def detect(
    image: np.ndarray,
    mask: np.ndarray | None = None,
    config: HarrisConfig = HarrisConfig(),
    *,
    region: HarrisRegion | None = None,
) -> np.ndarray:
    """Harris interest points of a gray image, strongest first.

    Parameters
    ----------
    image : (H, W) uint8
        Gray image.
    mask : (H, W) bool or None
        Pixels that show the scene (e.g. :func:`ring_mask`); None: the whole image.
    config
        Tunables (:class:`HarrisConfig`).
    region
        ``HarrisRegion.of(image.shape, mask, config)`` made once for a camera's frames (then
        ``mask`` is not read): the same points without recomputing the region per frame.

    Returns
    -------
    (N, 2) float64
        ``[u, v]`` (column, row) of at most ``config.max_points`` corners, whole pixels, strongest
        first; every point's window lies in the image and in ``mask``. (0, 2) when none.

    Raises
    ------
    ValueError
        ``image`` is not a 2-D uint8 array, ``mask`` is not a bool array of its shape, or
        ``region`` is for another shape or configuration.
    """
    return _detect(image, mask, config, False, region)[0]


def detect_subpixel(
    image: np.ndarray,
    mask: np.ndarray | None = None,
    config: HarrisConfig = HarrisConfig(),
    *,
    region: HarrisRegion | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`detect`'s corners and the sub-pixel peak of each one's Harris response.

    A whole pixel is up to half a pixel off the corner, and on soft (antialiased, defocused)
    edges the response's peak is flat, so which pixel wins shifts as the corner moves; the
    peak's position does not jump. It is the vertex of a parabola through the response at the
    corner and its two neighbours along each axis, on the very response the detector ranked
    (:func:`harris_response`, reused; with ``integration="box"``, OpenCV's ``cornerHarris`` of
    the same ``block_size``, computed for this). The matcher keeps the whole pixels (its windows
    are read without interpolation); the odometry lifts the sub-pixel ones to bearings.
    ``region`` as in :func:`detect`.

    Returns
    -------
    points : (N, 2) float64
        As :func:`detect`: whole pixels, strongest first.
    subpixel : (N, 2) float64
        ``[u, v]`` of each peak, within 0.5 px of its whole pixel along each axis (the whole
        pixel itself along an axis where the response is not a peak).
    """
    return _detect(image, mask, config, True, region)


def _detect(image, mask, config: HarrisConfig, subpixel: bool, region: HarrisRegion | None):
    """(points, sub-pixel points or None) of :func:`detect` / :func:`detect_subpixel`."""
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError("image must be a 2-D uint8 array (a gray image)")
    if region is None:
        region = HarrisRegion.of(image.shape, mask, config)
    elif region.shape != image.shape or region.config != config:
        raise ValueError(
            f"region is for {region.shape[1]}x{region.shape[0]} frames and {region.config}, "
            f"the image is {image.shape[1]}x{image.shape[0]}, the detector {config}"
        )
    none = np.zeros((0, 2), dtype=np.float64)
    if region.box is None:
        return none, none.copy() if subpixel else None
    # the response only over the region's bounding box plus the filters' reach (the mirror
    # ring of a catadioptric image leaves a third of the frame out): the same values inside
    v0, v1, u0, u1 = region.box
    if config.integration == "box":
        # OpenCV's response, threshold (the maximum inside the mask), 3x3 dilation, ranking (ties
        # in raster order) and spacing give the same corners on the crop as on the whole frame
        corners = cv2.goodFeaturesToTrack(
            np.ascontiguousarray(image[v0:v1, u0:u1]),
            maxCorners=config.max_points,
            qualityLevel=config.quality,
            minDistance=config.min_distance,
            mask=region.crop_mask,
            blockSize=config.block_size,
            useHarrisDetector=True,
            k=config.k,
        )
        if corners is None:
            return none, none.copy() if subpixel else None
        pts = np.round(corners.reshape(-1, 2).astype(np.float64)) + (u0, v0)
        if not subpixel:
            return pts, None
        # goodFeaturesToTrack keeps its response to itself: the same one, around each point
        return pts, _vertex(_box_neighbourhoods(image, pts, config.block_size, config.k), pts)
    response = harris_response(image[v0:v1, u0:u1], config)
    crop = region.region[v0:v1, u0:u1]
    # 3x3 non-maximum suppression: a pixel is a candidate if no neighbour is stronger
    peak = (response >= cv2.dilate(response, np.ones((3, 3), np.uint8))) & crop
    strongest = float(response[crop].max())
    if not strongest > 0:
        # no corner at all (a flat or edge-only image)
        return none, none.copy() if subpixel else None
    peak &= response > config.quality * strongest
    vs, us = np.nonzero(peak)
    order = np.argsort(-response[vs, us], kind="stable")  # strongest first, ties in raster order
    us = us[order].astype(np.float64) + u0
    vs = vs[order].astype(np.float64) + v0
    keep = np.empty(len(us), dtype=np.int64)
    n = _k._spread(us, vs, float(config.min_distance), int(config.max_points),
                   image.shape[0], image.shape[1], keep)  # fmt: skip
    pts = np.stack([us[keep[:n]], vs[keep[:n]]], axis=1)
    if not subpixel:
        return pts, None
    # the detector's own response at each point and its 8 neighbours (all inside the crop)
    d = np.arange(-1, 2)
    v = pts[:, 1].astype(np.int64)[:, None, None] - v0 + d[None, :, None]
    u = pts[:, 0].astype(np.int64)[:, None, None] - u0 + d[None, None, :]
    return pts, _vertex(response[v, u], pts)


def _box_neighbourhoods(image: np.ndarray, pts: np.ndarray, block: int, k: float) -> np.ndarray:
    """(N, 3, 3) float64 box Harris response (OpenCV's ``cornerHarris``: 3x3 Sobel, the tensor
    summed over ``block`` x ``block``, up to its constant scale, which moves no peak) at each
    whole-pixel point of ``pts`` (N, 2) ``[u, v]`` and its 8 neighbours, from patches of
    ``block + 4`` px around the points only (borders reflected as OpenCV's default; numba
    kernel :func:`pipeline.kernels.features._box_harris_3x3`)."""
    out = np.empty((len(pts), 3, 3))
    ij = np.ascontiguousarray(pts, dtype=np.int64)
    _k._box_harris_3x3(np.ascontiguousarray(image), ij, int(block), float(k), out)
    return out


def _vertex(nb: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 2) float64 sub-pixel peaks of whole-pixel ``pts`` (N, 2) ``[u, v]`` from ``nb``
    (N, 3, 3), the response at each point (``nb[:, 1, 1]``) and its neighbours (rows v - 1..v + 1,
    columns u - 1..u + 1): per axis, the vertex of the parabola through the three values on it,
    clipped to +-0.5 px; offset 0 where they are not a peak (curvature not negative)."""
    out = pts.astype(np.float64).copy()
    nb = nb.astype(np.float64)
    centre = nb[:, 1, 1]
    for axis, (lo, hi) in enumerate(((nb[:, 1, 0], nb[:, 1, 2]), (nb[:, 0, 1], nb[:, 2, 1]))):
        curv = lo - 2.0 * centre + hi
        peak = curv < 0.0
        d = np.zeros(len(out))
        d[peak] = 0.5 * (lo[peak] - hi[peak]) / curv[peak]
        out[:, axis] += np.clip(d, -0.5, 0.5)
    return out
