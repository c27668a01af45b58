"""Interest points: Harris corners, the N strongest with a spatial spread (seed 000, step 1).

:func:`detect` runs the Harris detector (OpenCV's ``goodFeaturesToTrack`` in Harris mode:
the Harris response, 3x3 non-maximum suppression, a quality floor relative to the strongest
corner, then the strongest corners first, each at least ``min_distance`` px from every stronger
one kept, which is the spatial spread). Points are whole pixels, so a 9x9 matching window is
read without interpolation. Where a point may lie:

- its whole matching window (``window`` x ``window``) lies inside the image (the border);
- its whole window lies inside ``mask`` (the mask is eroded by the window): with a catadioptric
  image, pass :func:`ring_mask` of the calibration's mirror ring, so no window straddles the
  mirror's rim or the camera's own reflection (those edges make strong, meaningless corners).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class HarrisConfig:
    """Every tunable of the interest points.

    Attributes
    ----------
    max_points
        N, the strongest corners kept (the paper had 113 perspective / 196 omnidirectional).
    quality
        Corners weaker than ``quality`` x the strongest response are dropped (OpenCV's
        ``qualityLevel``; 0.001 keeps weak but real corners of low-contrast indoor walls).
    min_distance
        Spatial spread, px: a corner closer than this to a stronger kept corner is dropped.
    block_size
        Harris structure-tensor neighbourhood, px (odd).
    k
        Harris' k (det - k trace^2), the usual 0.04.
    window
        Side of the matching window the point must leave room for (9: the paper's 9x9).
    """

    max_points: int = 300
    quality: float = 0.001
    min_distance: float = 5.0
    block_size: int = 3
    k: float = 0.04
    window: int = 9

    def __post_init__(self) -> None:
        if self.max_points < 1:
            raise ValueError(f"max_points must be >= 1, got {self.max_points}")
        if not 0.0 < self.quality < 1.0:
            raise ValueError(f"quality must be in (0, 1), got {self.quality}")
        if self.min_distance < 0:
            raise ValueError(f"min_distance must be >= 0, got {self.min_distance}")
        if self.block_size < 3 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 3, got {self.block_size}")
        if self.window < 1 or self.window % 2 == 0:
            raise ValueError(f"window must be odd and >= 1, got {self.window}")


def ring_mask(mirror, shape: tuple[int, int]) -> np.ndarray:
    """The pixels of the mirror's useful ring.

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
    h, w = int(shape[0]), int(shape[1])
    cx, cy = mirror.center
    r_min, r_max = mirror.radius
    v, u = np.mgrid[0:h, 0:w]
    r2 = (u - cx) ** 2 + (v - cy) ** 2
    return (r2 >= r_min**2) & (r2 <= r_max**2)


def calibration_mask(calibration, shape: tuple[int, int]) -> np.ndarray | None:
    """:func:`ring_mask` of ``calibration.mirror``, or None when the calibration has no ring."""
    if calibration is None or calibration.mirror is None:
        return None
    return ring_mask(calibration.mirror, shape)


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


def detect(
    image: np.ndarray, mask: np.ndarray | None = None, config: HarrisConfig = HarrisConfig()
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

    Returns
    -------
    (N, 2) float64
        ``[u, v]`` (column, row) of at most ``config.max_points`` corners, whole pixels, strongest
        first; every point's window lies in the image and in ``mask``. (0, 2) when none.

    Raises
    ------
    ValueError
        ``image`` is not a 2-D uint8 array or ``mask`` is not a bool array of its shape.
    """
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError("image must be a 2-D uint8 array (a gray image)")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != image.shape or mask.dtype != np.bool_:
            raise ValueError(f"mask must be a bool array of shape {image.shape}")
    region = valid_region(image.shape, mask, config.window)
    if not region.any():
        return np.zeros((0, 2), dtype=np.float64)
    corners = cv2.goodFeaturesToTrack(
        np.ascontiguousarray(image),
        maxCorners=config.max_points,
        qualityLevel=config.quality,
        minDistance=config.min_distance,
        mask=region.astype(np.uint8),
        blockSize=config.block_size,
        useHarrisDetector=True,
        k=config.k,
    )
    if corners is None:
        return np.zeros((0, 2), dtype=np.float64)
    return np.round(corners.reshape(-1, 2).astype(np.float64))
