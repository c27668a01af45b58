"""Harris interest points: count, spread, border, mirror ring."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hal.calibration import MirrorRing
from pipeline.features import HarrisConfig, detect, ring_mask, valid_region


def checkerboard(h=120, w=160, cell=10):
    v, u = np.mgrid[0:h, 0:w]
    return (((u // cell + v // cell) % 2) * 200 + 20).astype(np.uint8)


def test_finds_checkerboard_corners_whole_pixels_strongest_first():
    img = cv2.GaussianBlur(checkerboard(), (3, 3), 0.8)
    pts = detect(img, config=HarrisConfig(max_points=500))
    assert pts.dtype == np.float64 and pts.shape[1] == 2
    np.testing.assert_array_equal(pts, np.round(pts))
    # inner corners sit at multiples of 10 (between pixels 9 and 10): within 1 px of one
    near = np.abs(((pts + 0.5) % 10) - 5) >= 3.5
    assert near.all(axis=1).mean() > 0.9
    assert 100 <= len(pts) <= 500


def test_max_points_and_spread():
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 256, (200, 200), dtype=np.uint8), (5, 5), 1.2)
    cfg = HarrisConfig(max_points=50, min_distance=8.0)
    pts = detect(img, config=cfg)
    assert len(pts) == 50
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() >= 8.0 - 1e-9


def test_border_and_mask_keep_the_whole_window_inside():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (100, 120), dtype=np.uint8)
    ring = MirrorRing(center=(60.0, 50.0), radius=(15.0, 45.0))
    mask = ring_mask(ring, img.shape)
    pts = detect(img, mask, HarrisConfig(max_points=1000, min_distance=1.0))
    assert len(pts) > 50
    for u, v in pts.astype(int):
        assert 4 <= u <= 115 and 4 <= v <= 95
        assert mask[v - 4 : v + 5, u - 4 : u + 5].all()
    # the ring's own edges (a bright ring on black) give no corners: all are inside the region
    region = valid_region(img.shape, mask, 9)
    assert region[pts[:, 1].astype(int), pts[:, 0].astype(int)].all()


def test_bad_input():
    with pytest.raises(ValueError, match="uint8"):
        detect(np.zeros((10, 10)))
    with pytest.raises(ValueError, match="mask"):
        detect(np.zeros((10, 10), np.uint8), np.ones((9, 10), bool))
    with pytest.raises(ValueError):
        HarrisConfig(window=8)
    assert detect(np.zeros((6, 6), np.uint8)).shape == (0, 2)
    assert detect(np.full((50, 50), 7, np.uint8)).shape == (0, 2)


def _rectangles(shift, noise_seed, h=240, w=320):
    """Gray rectangles drawn 4x finer, moved by ``shift`` px, blurred, box-downsampled, with
    2.5 gray levels of noise: a scene whose corners a detector should find again."""
    rng = np.random.default_rng(5)
    big = np.full((4 * h, 4 * w), 90, np.float32)
    for _ in range(120):
        x, y = rng.integers(0, 4 * (w - 20), 2)
        dx, dy = rng.integers(20, 160, 2)
        cv2.rectangle(big, (int(x), int(y)), (int(x + dx), int(y + dy)),
                      float(rng.integers(30, 230)), -1)  # fmt: skip
    m = np.float32([[1, 0, 4 * shift[0]], [0, 1, 4 * shift[1]]])
    big = cv2.warpAffine(big, m, big.shape[::-1], borderMode=cv2.BORDER_REFLECT)
    img = cv2.resize(cv2.GaussianBlur(big, (0, 0), 2.0), (w, h), interpolation=cv2.INTER_AREA)
    img = img + np.random.default_rng(noise_seed).normal(0, 2.5, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _found_again(config: HarrisConfig) -> float:
    shares = []
    for k, shift in enumerate(((0.6, 0.3), (1.3, -0.7), (-0.4, 0.9))):
        p1 = detect(_rectangles((0.0, 0.0), k), config=config)
        p2 = detect(_rectangles(shift, k + 10), config=config)
        d = np.linalg.norm(p1[:, None] + np.array(shift) - p2[None], axis=2).min(axis=1)
        shares.append(float((d <= 2.0).mean()))
    return float(np.mean(shares))


def test_default_block_finds_corners_again_after_a_subpixel_move():
    # the same N per frame; a point is found again if frame 2 has one within 2 px of its move
    default = _found_again(HarrisConfig(max_points=100))
    narrow = _found_again(HarrisConfig(max_points=100, block_size=3))
    assert default >= 0.93
    assert default > narrow
