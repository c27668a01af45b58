"""Harris interest points: count, spread, border, mirror ring."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from hal.calibration import MirrorRing
from pipeline.features import (
    HarrisConfig,
    HarrisRegion,
    _vertex,
    detect,
    detect_subpixel,
    harris_response,
    ring_mask,
    valid_region,
)
from tests.nojit import run_without_jit


def checkerboard(h=120, w=160, cell=10):
    v, u = np.mgrid[0:h, 0:w]
    return (((u // cell + v // cell) % 2) * 200 + 20).astype(np.uint8)


@pytest.mark.parametrize("integration", ["box", "gaussian"])
def test_finds_checkerboard_corners_whole_pixels_strongest_first(integration):
    img = cv2.GaussianBlur(checkerboard(), (3, 3), 0.8)
    pts = detect(img, config=HarrisConfig(max_points=500, integration=integration))
    assert pts.dtype == np.float64 and pts.shape[1] == 2
    np.testing.assert_array_equal(pts, np.round(pts))
    # inner corners sit at multiples of 10 (between pixels 9 and 10): within 1 px of one
    near = np.abs(((pts + 0.5) % 10) - 5) >= 3.5
    assert near.all(axis=1).mean() > 0.9
    assert 100 <= len(pts) <= 500


@pytest.mark.parametrize("integration", ["box", "gaussian"])
def test_max_points_and_spread(integration):
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 256, (200, 200), dtype=np.uint8), (5, 5), 1.2)
    cfg = HarrisConfig(max_points=50, min_distance=8.0, integration=integration)
    pts = detect(img, config=cfg)
    assert len(pts) == 50
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() >= 8.0 - 1e-9


@pytest.mark.parametrize("integration", ["box", "gaussian"])
def test_border_and_mask_keep_the_whole_window_inside(integration):
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (100, 120), dtype=np.uint8)
    ring = MirrorRing(center=(60.0, 50.0), radius=(15.0, 45.0))
    mask = ring_mask(ring, img.shape)
    # small scales: white noise has a corner every few px (at the default scales, one per ~17 px)
    fine = HarrisConfig(max_points=1000, min_distance=1.0, integration=integration,
                        derivative_sigma=0.5, integration_sigma=1.0)  # fmt: skip
    pts = detect(img, mask, fine)
    assert len(pts) > 50
    for u, v in pts.astype(int):
        assert 4 <= u <= 115 and 4 <= v <= 95
        assert mask[v - 4 : v + 5, u - 4 : u + 5].all()
    # the ring's own edges (a bright ring on black) give no corners: all are inside the region
    region = valid_region(img.shape, mask, 9)
    assert region[pts[:, 1].astype(int), pts[:, 0].astype(int)].all()


def test_box_detector_on_the_ring_crop_is_opencvs_on_the_whole_frame():
    # the detector runs goodFeaturesToTrack on the ring's bounding box only: the same corners,
    # in the same order, as on the whole frame with the whole mask
    rng = np.random.default_rng(5)
    img = cv2.GaussianBlur(rng.integers(0, 256, (240, 320), dtype=np.uint8), (0, 0), 1.5)
    mask = ring_mask(MirrorRing(center=(170.0, 115.0), radius=(25.0, 100.0)), img.shape)
    cfg = HarrisConfig(integration="box", max_points=200)
    whole = cv2.goodFeaturesToTrack(
        img, maxCorners=200, qualityLevel=cfg.quality, minDistance=cfg.min_distance,
        mask=valid_region(img.shape, mask, 9).astype(np.uint8), blockSize=cfg.block_size,
        useHarrisDetector=True, k=cfg.k,
    )  # fmt: skip
    pts = detect(img, mask, cfg)
    assert len(pts) == 200
    np.testing.assert_array_equal(pts, np.round(whole.reshape(-1, 2).astype(np.float64)))


@pytest.mark.parametrize("integration", ["box", "gaussian"])
def test_a_region_made_once_gives_the_same_points(integration):
    rng = np.random.default_rng(6)
    cfg = HarrisConfig(integration=integration)
    mask = ring_mask(MirrorRing(center=(80.0, 60.0), radius=(15.0, 55.0)), (120, 160))
    region = HarrisRegion.of((120, 160), mask, cfg)
    for _ in range(3):
        img = cv2.GaussianBlur(rng.integers(0, 256, (120, 160), dtype=np.uint8), (0, 0), 1.0)
        a, b = detect_subpixel(img, mask, cfg), detect_subpixel(img, None, cfg, region=region)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    with pytest.raises(ValueError, match="region is for 160x120"):
        detect(np.zeros((100, 160), np.uint8), config=cfg, region=region)
    with pytest.raises(ValueError, match="region is for"):
        detect(np.zeros((120, 160), np.uint8), config=HarrisConfig(max_points=5), region=region)
    with pytest.raises(ValueError, match="mask"):
        HarrisRegion.of((120, 160), mask[:-1], cfg)


def test_bad_input():
    with pytest.raises(ValueError, match="uint8"):
        detect(np.zeros((10, 10)))
    with pytest.raises(ValueError, match="mask"):
        detect(np.zeros((10, 10), np.uint8), np.ones((9, 10), bool))
    with pytest.raises(ValueError):
        HarrisConfig(window=8)
    with pytest.raises(ValueError, match="integration"):
        HarrisConfig(integration="hann")
    for integration in ("box", "gaussian"):
        cfg = HarrisConfig(integration=integration)
        assert detect(np.zeros((6, 6), np.uint8), config=cfg).shape == (0, 2)
        assert detect(np.full((50, 50), 7, np.uint8), config=cfg).shape == (0, 2)


def _corner(x0: float, y0: float, size=(64, 64), s=1.0) -> np.ndarray:
    """A soft-edged bright quadrant (x > x0, y > y0): a blurred L corner at (x0, y0)."""
    y, x = np.mgrid[0 : size[1], 0 : size[0]].astype(np.float64)
    q = 1.0 / (1.0 + np.exp(-(x - x0) / s)) / (1.0 + np.exp(-(y - y0) / s))
    return np.round(60 + 130 * q).astype(np.uint8)


@pytest.mark.parametrize("integration", ["box", "gaussian"])
def test_subpixel_peaks_move_with_the_corner(integration):
    """The Harris peak of a blurred corner sits a fixed offset inside it; what matters for the
    bearings is that it follows the corner's sub-pixel moves (the whole pixel jumps by 0 or
    1). It is the parabola through the detector's own response: ``harris_response`` for the
    Gaussian detector, OpenCV's ``cornerHarris`` for the box one."""
    cfg = HarrisConfig(max_points=1, integration=integration)
    base = None
    for d in (0.0, 0.2, 0.4, 0.6, 0.8):
        image = _corner(30.1 + d, 31.3 + 0.5 * d)
        pts, sub = detect_subpixel(image, config=cfg)
        assert np.array_equal(pts, detect(image, config=cfg)) and len(pts) == 1
        u, v = pts[0].astype(int)
        assert abs(u - 30.1 - d) < 3 and abs(v - 31.3 - 0.5 * d) < 3  # the corner, not noise
        base = sub[0] if base is None else base
        assert np.all(np.abs(sub[0] - base - [d, 0.5 * d]) < 0.1)
        if integration == "box":
            R = cv2.cornerHarris(image, 7, 3, 0.04).astype(np.float64)
        else:
            R = harris_response(image, cfg).astype(np.float64)
        for axis, (lo, c, hi) in enumerate(
            ((R[v, u - 1], R[v, u], R[v, u + 1]), (R[v - 1, u], R[v, u], R[v + 1, u]))
        ):
            ref = pts[0, axis] + 0.5 * (lo - hi) / (lo - 2 * c + hi)
            assert sub[0, axis] == pytest.approx(ref, abs=1e-4)
    # no corner: nothing; a response that is not a peak along an axis: the whole pixel kept
    assert detect_subpixel(np.full((50, 50), 7, np.uint8), config=cfg)[1].shape == (0, 2)
    pts = np.array([[10.0, 10.0]])
    ramp = np.tile(np.arange(3.0), (1, 3, 1))  # rises along u, flat along v
    assert np.array_equal(_vertex(ramp, pts), pts)
    bump = np.tile(-((np.arange(3.0) - 1.3) ** 2), (1, 3, 1))
    assert _vertex(bump, pts)[0] == pytest.approx([10.3, 10.0])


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


def _found_again(detector) -> float:
    shares = []
    for k, shift in enumerate(((0.6, 0.3), (1.3, -0.7), (-0.4, 0.9))):
        p1 = detector(_rectangles((0.0, 0.0), k))
        p2 = detector(_rectangles(shift, k + 10))
        d = np.linalg.norm(p1[:, None] + np.array(shift) - p2[None], axis=2).min(axis=1)
        shares.append(float((d <= 2.0).mean()))
    return float(np.mean(shares))


def test_gaussian_scales_find_corners_again_after_a_subpixel_move():
    # the same N per frame; a point is found again if frame 2 has one within 2 px of its move.
    # Measured: Gaussian 1.4 / 2.8 px 0.98, finer scales 0.93, the box 7x7 0.96, box 3x3 0.92
    def found(**kw):
        cfg = HarrisConfig(max_points=100, **kw)
        return _found_again(lambda im: detect(im, config=cfg))

    gaussian = found(integration="gaussian")
    assert gaussian >= 0.96
    assert gaussian > found(integration="gaussian", derivative_sigma=0.7, integration_sigma=1.4)
    box7 = found(integration="box")
    assert gaussian > box7 > found(integration="box", block_size=3)


def test_response_is_the_gaussian_structure_tensor_and_spread_is_greedy():
    # a naive numpy reference of harris_response on a small image (sums of the 2.5-sigma
    # Gaussian kernel, reflected borders as OpenCV's default)
    img = cv2.GaussianBlur(checkerboard(60, 70, 12), (3, 3), 0.8)
    cfg = HarrisConfig(integration="gaussian", derivative_sigma=1.0, integration_sigma=2.0)

    def blur(a, sigma):
        half = int(np.ceil(2.5 * sigma))
        x = np.arange(-half, half + 1)
        g = np.exp(-0.5 * (x / sigma) ** 2)
        g /= g.sum()
        p = np.pad(a, half, mode="reflect")
        p = np.apply_along_axis(lambda r: np.convolve(r, g, mode="valid"), 1, p)
        return np.apply_along_axis(lambda c: np.convolve(c, g, mode="valid"), 0, p)

    f = blur(img.astype(np.float64), 1.0)
    p = np.pad(f, 1, mode="reflect")
    dx = (p[1:-1, 2:] - p[1:-1, :-2]) / 2
    dy = (p[2:, 1:-1] - p[:-2, 1:-1]) / 2
    q = np.pad(dx, 1, mode="reflect")
    ix = (q[:-2, 1:-1] + 2 * q[1:-1, 1:-1] + q[2:, 1:-1]) / 4
    q = np.pad(dy, 1, mode="reflect")
    iy = (q[1:-1, :-2] + 2 * q[1:-1, 1:-1] + q[1:-1, 2:]) / 4
    a, b, c = blur(ix * ix, 2.0), blur(iy * iy, 2.0), blur(ix * iy, 2.0)
    ref = a * b - c * c - cfg.k * (a + b) ** 2
    got = harris_response(img, cfg)
    inner = (slice(8, -8), slice(8, -8))  # OpenCV reflects without the edge pixel: skip borders
    np.testing.assert_allclose(got[inner], ref[inner], rtol=1e-3, atol=1e-3 * np.abs(ref).max())
    # the spread: every kept point is >= min_distance from every stronger kept one, and a
    # dropped peak lies within min_distance of a kept point stronger than itself
    cfg = HarrisConfig(max_points=1000, min_distance=7.0, integration="gaussian")
    pts = detect(img, config=cfg)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() >= 7.0
    r = harris_response(img, cfg)
    u, v = pts[:, 0].astype(int), pts[:, 1].astype(int)
    assert np.all(np.diff(r[v, u]) <= 0)  # strongest first
    region = valid_region(img.shape, None, cfg.window)
    peak = (r >= cv2.dilate(r, np.ones((3, 3), np.uint8))) & region & (r > 1e-3 * r[region].max())
    pv, pu = np.nonzero(peak)
    kept = {(int(a), int(b)) for a, b in zip(u, v, strict=True)}
    dropped = [(a, b) for a, b in zip(pu, pv, strict=True) if (a, b) not in kept]
    assert dropped
    for a, b in dropped:
        near = np.hypot(u - a, v - b) < 7.0
        assert (near & (r[v, u] >= r[b, a])).any()


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="already without JIT")
def test_spread_kernel_runs_without_jit():
    """The Gaussian detector's tests pass with NUMBA_DISABLE_JIT=1 (the spread kernel in plain
    Python)."""
    run_without_jit(
        __file__,
        (
            "test_response_is_the_gaussian_structure_tensor_and_spread_is_greedy",
            "test_max_points_and_spread",
            "test_border_and_mask_keep_the_whole_window_inside",
        ),
    )
