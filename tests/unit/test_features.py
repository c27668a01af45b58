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
