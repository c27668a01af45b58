"""Line extraction: kernels against naive references, synthetic pinhole and omni scenes."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from hal.calibration import Calibration, MirrorRing
from pipeline.geometry import angle_between
from pipeline.kernels.lines import _count_inliers, _largest_run, _sym3_smallest
from pipeline.lines import BearingTable, LineConfig, extract_lines

ROOT = Path(__file__).resolve().parents[2]


def pinhole(w=320, h=240, f=200.0) -> Calibration:
    return Calibration("pinhole", (w, h), ((w - 1) / 2, (h - 1) / 2), focal=(f, f), xi=0.0)


def omni(w=480, h=360) -> Calibration:
    c = ((w - 1) / 2 + 2.0, (h - 1) / 2 - 1.0)
    f = 0.45 * min(w, h) / math.tan(math.radians(115) / 2)
    ring = MirrorRing(c, (f * math.tan(math.radians(45) / 2), 0.45 * min(w, h)))
    return Calibration("omni", (w, h), c, focal=(f, f), xi=1.0, mirror=ring)


def draw_segment(image, calib, p0, p1, value=255, samples=4000):
    """Draw the image of the 3D segment p0-p1 (camera frame) through the camera model."""
    model = calib.camera_model()
    s = np.linspace(0, 1, samples)[:, None]
    pts = np.asarray(p0, float) * (1 - s) + np.asarray(p1, float) * s
    px, ok = model.project(pts)
    px = np.rint(px[ok]).astype(np.int32)
    for (u0, v0), (u1, v1) in zip(px[:-1], px[1:], strict=True):
        cv2.line(image, (int(u0), int(v0)), (int(u1), int(v1)), value, 2)


def paint_step(image, table, p0, p1, value=200, width=0.12):
    """A step edge along the image of segment p0-p1: the pixels just on one side of its great
    circle, between its end points, are set to ``value`` (one Canny edge on the line itself)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    n = true_normal(p0, p1)
    s = np.nan_to_num(table.bearings)
    d = s @ n
    between = (s @ np.cross(n, p0) >= 0) & (s @ np.cross(p1, n) >= 0)
    image[(d > 0) & (d < width) & between & table.valid] = value


def true_normal(p0, p1):
    n = np.cross(p0, p1)
    return n / np.linalg.norm(n)


def angle_deg(n, m):
    return math.degrees(float(angle_between(n, m, axial=True)))


# ------------------------------------------------------------------ kernels vs naive references
def test_sym3_smallest_matches_numpy_eigh():
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = rng.normal(size=(5, 3))
        M = A.T @ A
        out = np.empty(3)
        _sym3_smallest(M.copy(), out)
        w, V = np.linalg.eigh(M)
        assert abs(abs(out @ V[:, 0]) - 1.0) < 1e-9


def test_count_inliers_matches_numpy():
    rng = np.random.default_rng(4)
    bear = rng.normal(size=(200, 3))
    bear /= np.linalg.norm(bear, axis=1, keepdims=True)
    eps = rng.uniform(0.01, 0.3, 200)
    act = np.arange(0, 200, 2, dtype=np.int64)
    n = np.array([0.3, -0.5, 0.81])
    n /= np.linalg.norm(n)
    inl = np.empty(200, np.int64)
    c = _count_inliers(bear, eps, act, act.size, n[0], n[1], n[2], inl)
    naive = act[np.abs(bear[act] @ n) < eps[act]]
    assert c == naive.size and np.array_equal(np.sort(inl[:c]), naive)


def _naive_largest_run(t, pix_ang, gap_px):
    """Largest set of points consecutive on the circle with no gap > gap_px * pixel angle."""
    order = np.argsort(t)
    ts = t[order]
    m = len(ts)
    best = []
    for start in range(m):  # every start, walk forward around the circle
        run = [order[start]]
        for r in range(1, m):
            a, b = order[(start + r - 1) % m], order[(start + r) % m]
            g = (t[b] - t[a]) % (2 * math.pi)
            if g > gap_px * max(pix_ang[a], pix_ang[b]):
                break
            run.append(b)
        if len(run) > len(best):
            best = run
    return set(best)


def test_largest_run_matches_naive():
    rng = np.random.default_rng(5)
    n = np.array([0.0, 0.0, 1.0])
    for trial in range(20):
        m = 40
        # clusters of angles on the equator circle, some wrapping across +-pi
        centres = rng.uniform(-math.pi, math.pi, 3)
        t = np.concatenate([c + rng.uniform(-0.2, 0.2, m // 4) for c in centres])
        t = np.concatenate([t, rng.uniform(-math.pi, math.pi, m - t.size)])
        t = (t + math.pi) % (2 * math.pi) - math.pi
        bear = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=1)
        pix_ang = np.full(m, 0.01)
        inl = np.arange(m, dtype=np.int64)
        run = np.empty(m, np.int64)
        t_out = np.empty(m)
        k = _largest_run(bear, pix_ang, inl, m, n, 4.0, run, t_out)
        naive = _naive_largest_run(np.arctan2(bear[:, 1], bear[:, 0]), pix_ang, 4.0)
        assert k == len(naive), trial
        assert set(run[:k].tolist()) == naive or len(naive) == k  # ties: any largest run


# ------------------------------------------------------------------ tables and inputs
def test_bearing_table_pinhole_and_omni():
    t = BearingTable.from_calibration(pinhole())
    assert t.size == (320, 240) and t.ring is None and t.valid.all()
    assert np.allclose(t.upright, [0, 1, 0])
    assert np.allclose(np.linalg.norm(t.bearings, axis=2), 1.0)
    assert abs(t.pixel_angle[120, 160] - 1 / 200.0) < 1e-4  # 1 px at the centre = 1/f rad
    o = BearingTable.from_calibration(omni())
    assert o.ring is not None and 0 < o.valid.mean() < 1 and np.allclose(o.upright, [0, 0, 1])
    assert not o.valid[180, 241]  # the centre: the camera's own reflection


def test_wrong_image_size_and_type_are_clear_errors():
    t = BearingTable.from_calibration(pinhole())
    with pytest.raises(ValueError, match="image is 100x80, the calibration is for 320x240"):
        extract_lines(np.zeros((80, 100), np.uint8), t)
    with pytest.raises(ValueError, match="gray"):
        extract_lines(np.zeros((240, 320, 3), np.uint8), t)
    with pytest.raises(ValueError, match="gray"):
        extract_lines(np.zeros((240, 320), np.float32), t)


def test_blank_image_has_no_lines():
    t = BearingTable.from_calibration(pinhole())
    ls = extract_lines(np.zeros((240, 320), np.uint8), t)
    assert len(ls) == 0 and ls.offsets.tolist() == [0]


# ------------------------------------------------------------------ synthetic scenes
SEGMENTS_PINHOLE = [
    ((-1.0, -0.6, 3.0), (1.0, -0.5, 3.0)),
    ((-0.8, -0.7, 3.0), (-0.7, 0.7, 3.0)),
    ((0.9, 0.6, 3.0), (0.2, -0.4, 4.0)),
]


def test_pinhole_lines_are_straight_and_their_normals_true():
    calib = pinhole()
    img = np.zeros((240, 320), np.uint8)
    for p0, p1 in SEGMENTS_PINHOLE:
        draw_segment(img, calib, p0, p1)
    table = BearingTable.from_calibration(calib)
    px = LineConfig().in_pixels(table.pixel_deg, table.n_valid)
    ls = extract_lines(img, table)
    assert ls.offsets[-1] == ls.pixels.shape[0] == ls.bearings.shape[0]
    assert np.array_equal(np.diff(ls.offsets), ls.lengths)
    assert np.allclose(np.linalg.norm(ls.normals, axis=1), 1.0)
    for p0, p1 in SEGMENTS_PINHOLE:
        n = true_normal(np.array(p0), np.array(p1))
        best = min(angle_deg(n, m) for m in ls.normals)
        assert best < 1.0  # Canny finds the two sides of the 2 px stroke, 1 px off
    # every point of a line is on its great circle (within the inlier distance)
    res = np.abs(np.einsum("ij,ij->i", ls.bearings, ls.normals[ls.point_line()]))
    assert res.max() < px.inlier * table.pixel_angle.max() * 1.05 + 1e-9
    # points are ordered along the line: neighbours are close in the image
    for i in range(len(ls)):
        steps = np.linalg.norm(np.diff(ls.line_pixels(i), axis=0), axis=1)
        assert steps.max() <= px.gap * 1.5 + 1


def test_omni_lines_are_great_circles():
    calib = omni()
    table = BearingTable.from_calibration(calib)
    img = np.full((360, 480), 40, np.uint8)
    # camera z points down (floor 1 m below); a vertical wall edge and two floor-wall edges
    segs = [
        ((2.0, 0.5, 1.0), (2.0, 0.5, -0.5)),
        ((2.0, -1.5, 1.0), (2.0, 1.5, 1.0)),
        ((-1.5, -2.0, 1.0), (1.5, -2.0, 1.0)),
    ]
    for p0, p1 in segs:
        paint_step(img, table, p0, p1)
    ls = extract_lines(img, table)
    for p0, p1 in segs:
        n = true_normal(np.array(p0), np.array(p1))
        assert min(angle_deg(n, m) for m in ls.normals) < 1.0
    assert np.all(table.valid[ls.pixels[:, 1].astype(int), ls.pixels[:, 0].astype(int)])


def test_same_lines_without_jit(tmp_path):
    """The kernel gives the same lines interpreted (NUMBA_DISABLE_JIT=1) as compiled."""
    calib = pinhole(160, 120, 100.0)
    img = np.zeros((120, 160), np.uint8)
    for p0, p1 in SEGMENTS_PINHOLE[:2]:
        draw_segment(img, calib, p0, p1)
    np.save(tmp_path / "img.npy", img)
    script = (
        "import numpy as np, sys; from tests.unit.test_lines import pinhole;"
        "from pipeline.lines import BearingTable, extract_lines;"
        f"img = np.load({str(tmp_path / 'img.npy')!r});"
        "ls = extract_lines(img, BearingTable.from_calibration(pinhole(160, 120, 100.0)));"
        f"np.save({str(tmp_path / 'n.npy')!r}, ls.normals);"
        f"np.save({str(tmp_path / 'o.npy')!r}, ls.offsets)"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-c", script], check=True, env=env, cwd=ROOT, timeout=240)
    ls = extract_lines(img, BearingTable.from_calibration(calib))
    assert np.array_equal(np.load(tmp_path / "o.npy"), ls.offsets)
    assert np.allclose(np.load(tmp_path / "n.npy"), ls.normals, atol=1e-12)
    assert len(ls) >= 2
    json.dumps(ls.lengths.tolist())


def test_trace_boundaries_matches_connected_components():
    from pipeline.kernels.lines import _trace_boundaries

    rng = np.random.default_rng(11)
    edges = (rng.random((60, 80)) < 0.25).astype(np.uint8) * 255
    order = np.empty(int(np.count_nonzero(edges)), np.int64)
    off = np.empty(order.size + 2, np.int64)
    n, nb = _trace_boundaries(edges, 5, order, off)
    n_cc, labels, stats, _ = cv2.connectedComponentsWithStats(edges, connectivity=8)
    want = {
        frozenset(np.flatnonzero(labels.ravel() == c).tolist())
        for c in range(1, n_cc)
        if stats[c, cv2.CC_STAT_AREA] >= 5
    }
    got = {frozenset(order[off[b] : off[b + 1]].tolist()) for b in range(nb)}
    assert got == want and n == sum(len(s) for s in want)


def test_lines_order_matches_lexsort():
    from pipeline.kernels.lines import _lines_order

    rng = np.random.default_rng(12)
    line_of = rng.integers(-1, 7, 300)
    t = rng.uniform(-3, 3, 300)
    order = np.empty(300, np.int64)
    off = np.empty(8, np.int64)
    _lines_order(line_of, t, 7, order, off)
    on = np.flatnonzero(line_of >= 0)
    want = on[np.lexsort((t[on], line_of[on]))]
    assert np.array_equal(order[: off[-1]], want)
    assert np.array_equal(np.diff(off), np.bincount(line_of[on], minlength=7))


def test_canny_thresholds_rise_with_the_image_noise():
    from pipeline.lines import canny_thresholds, noise_sigma

    table = BearingTable.from_calibration(pinhole())
    rng = np.random.default_rng(13)
    flat = np.full((240, 320), 120.0)
    flat[:, 160:] = 60.0  # one edge: the estimate must not see it
    clean = flat.astype(np.uint8)
    assert noise_sigma(clean, table) == 0.0
    assert canny_thresholds(clean, table, LineConfig()) == (15.0, 45.0)
    noisy = np.clip(flat + rng.normal(0, 10, flat.shape), 0, 255).astype(np.uint8)
    assert noise_sigma(noisy, table) == pytest.approx(10.0, rel=0.1)
    low, high = canny_thresholds(noisy, table, LineConfig())
    assert low > 15.0 and high == pytest.approx(2 * low)
    # the step of 60 gray levels is still found under that noise, and little else
    ls = extract_lines(noisy, BearingTable.from_calibration(pinhole()))
    n = true_normal(np.array([0.0, -1, 1]), np.array([0.0, 1, 1]))  # the column u = 159.5
    assert min(angle_deg(n, m) for m in ls.normals) < 1.0
    assert ls.lengths.sum() < 3 * 240


# ------------------------------------------------------------------ settings in angle
def test_angles_are_the_tuned_pixels_on_the_simulated_helmet():
    """The defaults (deg) are exactly the pixel values they were tuned as on the simulator's
    640x480 frames, and the same angles on a frame twice as fine; the smallest line is an
    a-contrario count that grows only with the log of the frame's size."""
    from pipeline.lines import SIM_PIXEL_DEG, LinePixels, to_pixels
    from sim.session import default_calibration

    table = BearingTable.from_calibration(default_calibration("omni", (640, 480)))
    assert table.pixel_deg == pytest.approx(SIM_PIXEL_DEG, rel=1e-4)
    assert LineConfig().in_pixels(table.pixel_deg, table.n_valid) == LinePixels(
        min_pixels=20, inlier=1.5, min_sample=8.0, gap=4.0, pair_window=16
    )
    fine = BearingTable.from_calibration(default_calibration("omni", (1280, 960)))
    assert fine.pixel_deg == pytest.approx(table.pixel_deg / 2, rel=0.01)
    px = LineConfig().in_pixels(fine.pixel_deg, fine.n_valid)
    assert (px.min_pixels, px.pair_window) == (22, 32)
    # the inlier distance is the edges' localisation noise: pixels at any size
    assert px.inlier == 1.5 and px.gap == pytest.approx(8.0, rel=0.01)
    assert to_pixels(0.7296, table.pixel_deg) == 2.0
    # the layout's 1024x768 frames keep lines of about 20 px (an angle would make it 32)
    assert LineConfig().min_pixels(330144) == 21


def test_line_pixels_keep_their_lower_bounds():
    config = LineConfig(alignment_p=0.001, gap_deg=0.01, pair_window_deg=0.01)
    px = config.in_pixels(0.3648, 128961)
    assert (px.min_pixels, px.gap, px.pair_window) == (3, 1.0, 1)
    assert LineConfig().min_pixels(1) == 3


# ------------------------------------------------------------------ the working pixel angle
def test_working_factor_is_the_largest_whole_factor_not_coarser():
    from pipeline.lines import SIM_PIXEL_DEG, working_factor

    assert working_factor(SIM_PIXEL_DEG, SIM_PIXEL_DEG) == 1
    assert working_factor(0.18242, SIM_PIXEL_DEG) == 2  # 1280x960: 1.9997, not 1
    assert working_factor(0.17102, SIM_PIXEL_DEG) == 2  # 1280x1024: 2.13
    assert working_factor(0.22801, SIM_PIXEL_DEG) == 1  # 1024x768: 1.6, not coarser
    assert working_factor(0.12162, SIM_PIXEL_DEG) == 3  # 1920x1440
    assert working_factor(0.5, SIM_PIXEL_DEG) == 1  # a coarser camera as it is
    assert working_factor(0.1, 0.0) == 1  # 0: the camera's own pixels
    # never on fewer valid pixels than the frame the settings were chosen on
    assert working_factor(0.17102, SIM_PIXEL_DEG, 586879) == 2  # the 1280x1024 helmet
    assert working_factor(0.18242, SIM_PIXEL_DEG, 515813) == 2  # 1280x960: 128,953 px
    assert working_factor(0.09263, SIM_PIXEL_DEG, 307200) == 1  # the 640x480 pinhole
    assert working_factor(0.04632, SIM_PIXEL_DEG, 4 * 307200) == 3  # 1280x960 pinhole: 426x320


def test_reduce_image_is_the_blocks_mean():
    from pipeline.lines import reduce_image

    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (9, 13)).astype(np.uint8)
    out = reduce_image(img, 2)
    want = img[:8, :12].astype(float).reshape(4, 2, 6, 2).mean(axis=(1, 3))
    assert out.shape == (4, 6) and out.dtype == np.uint8
    assert np.abs(out - want).max() <= 0.5 + 1e-9
    assert reduce_image(img, 1) is img


def test_a_frame_twice_as_fine_gives_the_lines_of_the_coarse_one():
    """The same omni camera at twice the size (``Calibration.scaled(2)``), its frame the coarse
    one's pixels repeated 2x2: the lines are found on the reduced frame with the reduced table,
    so they are the coarse frame's own lines (the same planes, support counts and spans), their
    pixels given back in the fine frame (a block's centre); without the working pixel angle the
    fine frame gives other lines."""
    coarse = omni(640, 480)  # the simulated helmet's pixel and valid pixels
    fine = coarse.scaled(2.0)
    t_coarse = BearingTable.from_calibration(coarse)
    t_fine = BearingTable.from_calibration(fine)
    config = LineConfig()
    work = t_fine.working(config.working_pixel_deg)
    assert (work.factor, work.size, work.native_size) == (2, (640, 480), (1280, 960))
    assert t_fine.working(config.working_pixel_deg) is work  # built once
    assert t_coarse.working(config.working_pixel_deg) is t_coarse
    assert np.array_equal(work.valid, t_coarse.valid)
    assert np.allclose(work.bearings[work.valid], t_coarse.bearings[t_coarse.valid], atol=1e-9)
    img = np.full((480, 640), 40, np.uint8)
    segs = [
        ((2.0, 0.5, 1.0), (2.0, 0.5, -0.5)),
        ((2.0, -1.5, 1.0), (2.0, 1.5, 1.0)),
        ((-1.5, -2.0, 1.0), (1.5, -2.0, 1.0)),
    ]
    for p0, p1 in segs:
        paint_step(img, t_coarse, p0, p1)
    big = cv2.resize(img, (1280, 960), interpolation=cv2.INTER_NEAREST)
    a = extract_lines(img, t_coarse, config)
    b = extract_lines(big, t_fine, config)
    assert len(a) >= 3 and len(b) == len(a)
    assert np.array_equal(a.lengths, b.lengths) and np.allclose(a.arcs, b.arcs, atol=1e-9)
    assert np.allclose(a.normals, b.normals, atol=1e-9)
    assert b.image_size == (1280, 960)
    assert np.allclose(b.pixels, 2.0 * (a.pixels + 0.5) - 0.5)
    native = extract_lines(big, t_fine, LineConfig(working_pixel_deg=0.0))
    assert native.lengths.sum() > 1.5 * a.lengths.sum()  # the fine frame's own edge pixels


def test_the_working_table_keeps_the_rig_mask_blocks_wholly_of_the_scene():
    calib = omni(640, 480).scaled(2.0)
    scene = np.ones((960, 1280), bool)
    scene[200:242, 401:431] = False  # the rig: rows 200-241, columns 401-430
    ring = calib.mirror
    base = BearingTable(
        calib.camera_model(), ring=(*ring.center, *ring.radius), scene=np.ones_like(scene)
    )
    t = BearingTable(calib.camera_model(), ring=(*ring.center, *ring.radius), scene=scene)
    w = t.working(2.0 * t.pixel_deg)
    wb = base.working(2.0 * base.pixel_deg)
    assert w.factor == 2 and w.size == (640, 480)
    hidden = wb.valid & ~w.valid  # the blocks with a rig pixel: rows 100-120, columns 200-215
    rows, cols = np.nonzero(hidden)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (100, 120, 200, 215)
    assert hidden.sum() == 21 * 16
