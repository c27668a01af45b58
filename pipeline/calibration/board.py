"""The checkerboard: its points on the board and its corners found in an image.

``COLSxROWS`` is OpenCV's pattern size: the *inner* corners of a row and of a column (a board
of 9 x 7 squares has 8 x 6). Corners come in OpenCV's order, row by row.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: cornerSubPix's largest half window (px), its share of the nearest corner's distance (a window
#: reaching the next corner pulls towards it) and stop criteria
SUBPIX_WINDOW = 5
SUBPIX_SHARE = 0.4
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
#: images whose shorter side is below this are also searched at twice the size (small squares)
UPSCALE_BELOW = 800
#: on a small image, corners closer than this (px) are found again by the sector detector with its
#: own sub-pixel fit on a copy these many times the size (the next when it fails: a board of 6 px
#: squares found only at 3x, 0.08 px; cornerSubPix 0.48 px), not cornerSubPix: its window (below
#: the spacing) is then too small. Measured on the 640x480 helmet's boards (squares 4-17 px), error
#: to the true corners: cornerSubPix 0.27-0.80 px RMS per board with a 5x5 window, the sector
#: detector with CALIB_CB_ACCURACY on the 2x copy 0.05-0.12 px; with windows of 11x11, 0.07-0.11
#: either way. Not on large images: there it took 65-80 s for 20 boards (2x copies of 1280x1024)
#: and moved focal and xi within their std (0.75 %) the wrong way
FINE_BELOW_PX = SUBPIX_WINDOW / SUBPIX_SHARE
FINE_SCALES = (2, 3)


def parse_pattern(text: str) -> tuple[int, int]:
    """``"COLSxROWS"`` -> ``(cols, rows)`` inner corners, each >= 3 (OpenCV's detectors' least).

    Raises
    ------
    ValueError
        Not two integers >= 3 joined by ``x``.
    """
    parts = str(text).lower().split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError:
        raise ValueError(
            f"--board: expected COLSxROWS inner corners (e.g. 8x6), got {text!r}"
        ) from None
    if cols < 3 or rows < 3:
        raise ValueError(f"--board: expected at least 3x3 inner corners, got {text!r}")
    return cols, rows


def board_points(pattern: tuple[int, int], square: float) -> np.ndarray:
    """(cols * rows, 3) float64 m: the inner corners on the board (z = 0), OpenCV's order."""
    cols, rows = pattern
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * float(square)


@dataclass
class Detection:
    """The corners of one image, or why there are none.

    Attributes
    ----------
    name : str
        The image (its path).
    corners : (cols * rows, 2) float64 or None
        Pixels (column, row; origin at the centre of the top-left pixel).
    reason : str
        Empty when found, else why not ("no board found", "corners off the mirror ring", ...).
    """

    name: str
    corners: np.ndarray | None
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.corners is not None


def _masked(gray: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """The image with everything off the mask set to the ring's median gray (no rim edges)."""
    if mask is None:
        return gray
    out = gray.copy()
    out[~mask] = np.uint8(np.median(gray[mask])) if mask.any() else 0
    return out


def _spacing(corners: np.ndarray) -> float:
    """The smallest distance between two of ``corners`` (N, 2), px."""
    pts = corners.reshape(-1, 2)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(np.min(d))


def _subpix(gray: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """``corners`` (N, 2) refined by cornerSubPix, its window below the corners' spacing."""
    pts = corners.reshape(-1, 2).astype(np.float32)
    half = int(np.clip(SUBPIX_SHARE * _spacing(pts), 2, SUBPIX_WINDOW))
    refined = cv2.cornerSubPix(gray, pts.reshape(-1, 1, 2), (half, half), (-1, -1), SUBPIX_CRITERIA)
    return refined.reshape(-1, 2).astype(np.float64)


def _classic(gray: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(gray, pattern, flags=flags)
    return _subpix(gray, corners) if ok else None


def _sector(gray: np.ndarray, pattern: tuple[int, int], scale: int) -> np.ndarray | None:
    img = gray
    if scale != 1:
        img = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    # without CALIB_CB_ACCURACY (3-4x slower): cornerSubPix on the image refines them
    ok, corners = cv2.findChessboardCornersSB(img, pattern, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    # pixel centres: u = (u' + 0.5) / scale - 0.5
    return _subpix(gray, (corners.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5)


def _fine(gray: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """The sector detector's corners with its own sub-pixel fit (``CALIB_CB_ACCURACY``) on the
    first copy of :data:`FINE_SCALES` where it finds the board, in ``gray``'s pixels, or None."""
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY
    for scale in FINE_SCALES:
        big = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        ok, corners = cv2.findChessboardCornersSB(big, pattern, flags=flags)
        if ok:
            return (corners.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5
    return None


def find_corners(
    gray: np.ndarray,
    pattern: tuple[int, int],
    *,
    mask: np.ndarray | None = None,
    name: str = "image",
) -> Detection:
    """The board's inner corners in ``gray`` ((H, W) uint8), inside ``mask`` ((H, W) bool).

    OpenCV's ``findChessboardCorners`` + ``cornerSubPix`` first (fast); where it fails,
    ``findChessboardCornersSB`` (the sector-based detector: sturdier on the warped squares of a
    mirror image), also on a 2x copy of a small image. On a small image, corners closer than
    :data:`FINE_BELOW_PX` are found again by :func:`_fine` (kept when it finds the board).
    Corners off the mask are refused.
    """
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"{name}: expected a grayscale uint8 image, got {gray.dtype} {gray.shape}")
    img = _masked(gray, mask)
    corners = _classic(img, pattern)
    if corners is None:
        corners = _sector(img, pattern, 1)
    if corners is None and min(img.shape) < UPSCALE_BELOW:
        corners = _sector(img, pattern, 2)
    if corners is None:
        return Detection(name, None, f"no {pattern[0]}x{pattern[1]} board found")
    if min(img.shape) < UPSCALE_BELOW and _spacing(corners) < FINE_BELOW_PX:
        fine = _fine(img, pattern)
        if fine is not None:
            corners = fine
    if mask is not None:
        h, w = mask.shape
        iu = np.clip(np.rint(corners[:, 0]).astype(int), 0, w - 1)
        iv = np.clip(np.rint(corners[:, 1]).astype(int), 0, h - 1)
        off = int(np.count_nonzero(~mask[iv, iu]))
        if off:
            return Detection(name, None, f"{off} corners off the mirror ring")
    return Detection(name, corners)
