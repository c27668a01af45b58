"""The wide-angle camera models: double sphere, extended unified and Kannala-Brandt, against
their published equations (written out here from the papers, point by point), OpenCV's fisheye
functions (KB), and their own inverses."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from hal.camera_model import (
    DoubleSphereModel,
    EucmModel,
    KannalaBrandtModel,
    OmniModel,
    kb_theta_max,
)

SIZE = (1280, 1024)
FOCAL = (351.5, 349.25)
CENTER = (641.3, 510.7)


def _ds_paper(p, fx, fy, cx, cy, xi, alpha):
    """Usenko, Demmel & Cremers 2018, eqs. 40-45: the pixel, or None outside Omega."""
    x, y, z = p
    d1 = math.sqrt(x * x + y * y + z * z)
    d2 = math.sqrt(x * x + y * y + (xi * d1 + z) ** 2)
    w1 = alpha / (1 - alpha) if alpha <= 0.5 else (1 - alpha) / alpha
    w2 = (w1 + xi) / math.sqrt(2 * w1 * xi + xi * xi + 1)
    if not z > -w2 * d1:
        return None
    den = alpha * d2 + (1 - alpha) * (xi * d1 + z)
    return fx * x / den + cx, fy * y / den + cy


def _ds_paper_unproject(u, v, fx, fy, cx, cy, xi, alpha):
    """Eqs. 46-50."""
    mx, my = (u - cx) / fx, (v - cy) / fy
    r2 = mx * mx + my * my
    mz = (1 - alpha * alpha * r2) / (alpha * math.sqrt(1 - (2 * alpha - 1) * r2) + 1 - alpha)
    k = (mz * xi + math.sqrt(mz * mz + (1 - xi * xi) * r2)) / (mz * mz + r2)
    return np.array([k * mx, k * my, k * mz - xi])


def _eucm_paper(p, fx, fy, cx, cy, alpha, beta):
    """Khomutenko, Garcia & Martinet 2016, eqs. 6-8 (validity as Usenko et al., eq. 22)."""
    x, y, z = p
    d = math.sqrt(beta * (x * x + y * y) + z * z)
    w = alpha / (1 - alpha) if alpha <= 0.5 else (1 - alpha) / alpha
    if not z > -w * d:
        return None
    den = alpha * d + (1 - alpha) * z
    return fx * x / den + cx, fy * y / den + cy


def _eucm_paper_unproject(u, v, fx, fy, cx, cy, alpha, beta):
    mx, my = (u - cx) / fx, (v - cy) / fy
    r2 = mx * mx + my * my
    mz = (1 - beta * alpha * alpha * r2) / (
        alpha * math.sqrt(1 - (2 * alpha - 1) * beta * r2) + 1 - alpha
    )
    b = np.array([mx, my, mz])
    return b / np.linalg.norm(b)


def _kb_paper(p, fx, fy, cx, cy, k):
    """Kannala & Brandt 2006, eq. 6 with 4 terms: r(theta) = theta + k1 theta^3 + ... ."""
    x, y, z = p
    theta = math.atan2(math.hypot(x, y), z)
    r = theta + k[0] * theta**3 + k[1] * theta**5 + k[2] * theta**7 + k[3] * theta**9
    phi = math.atan2(y, x)
    return fx * r * math.cos(phi) + cx, fy * r * math.sin(phi) + cy


def _units(n, seed):
    pts = np.random.default_rng(seed).normal(size=(n, 3))
    return pts / np.linalg.norm(pts, axis=1, keepdims=True)


DS = [(-0.2, 0.6), (0.3, 0.4), (-0.05, 0.55), (0.0, 0.5)]
EUCM = [(0.6, 1.1), (0.4, 0.9), (0.65, 0.7), (0.5, 1.0)]
KB = [(0.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.003, -0.0005), (-0.3, 0.05, 0.0, 0.0)]


def _models():
    out = [DoubleSphereModel(SIZE, xi, a, FOCAL, CENTER) for xi, a in DS]
    out += [EucmModel(SIZE, a, b, FOCAL, CENTER) for a, b in EUCM]
    return out + [KannalaBrandtModel(SIZE, FOCAL, CENTER, k) for k in KB]


@pytest.mark.parametrize(("xi", "alpha"), DS)
def test_double_sphere_follows_the_papers_equations(xi, alpha):
    model = DoubleSphereModel(SIZE, xi, alpha, FOCAL, CENTER)
    pts = _units(3000, 1)
    px, ok = model.project(pts, within_image=False, backend="numpy")
    for p, q, valid in zip(pts, px, ok, strict=True):
        ref = _ds_paper(p, *FOCAL, *CENTER, xi, alpha)
        assert valid == (ref is not None)
        if valid:
            np.testing.assert_allclose(q, ref, rtol=0, atol=1e-9)
            b = _ds_paper_unproject(*q, *FOCAL, *CENTER, xi, alpha)
            np.testing.assert_allclose(model.lift(q[None], backend="numpy")[0], b, atol=1e-12)


@pytest.mark.parametrize(("alpha", "beta"), EUCM)
def test_eucm_follows_the_papers_equations(alpha, beta):
    model = EucmModel(SIZE, alpha, beta, FOCAL, CENTER)
    pts = _units(3000, 2)
    px, ok = model.project(pts, within_image=False, backend="numpy")
    for p, q, valid in zip(pts, px, ok, strict=True):
        ref = _eucm_paper(p, *FOCAL, *CENTER, alpha, beta)
        assert valid == (ref is not None)
        if valid:
            np.testing.assert_allclose(q, ref, rtol=0, atol=1e-9)
            b = _eucm_paper_unproject(*q, *FOCAL, *CENTER, alpha, beta)
            np.testing.assert_allclose(model.lift(q[None], backend="numpy")[0], b, atol=1e-12)


@pytest.mark.parametrize("k", KB)
def test_kannala_brandt_follows_the_paper_and_opencv_fisheye(k):
    model = KannalaBrandtModel(SIZE, FOCAL, CENTER, k)
    pts = _units(3000, 3)
    px, ok = model.project(pts, within_image=False, backend="numpy")
    for p, q in zip(pts[ok], px[ok], strict=True):
        np.testing.assert_allclose(q, _kb_paper(p, *FOCAL, *CENTER, k), rtol=0, atol=1e-9)
    # OpenCV's fisheye: points in front of the camera (it divides by z)
    front = pts[(pts[:, 2] > 0.05) & ok]
    K = np.array([[FOCAL[0], 0.0, CENTER[0]], [0.0, FOCAL[1], CENTER[1]], [0.0, 0.0, 1.0]])
    D = np.array(k, dtype=np.float64)
    ref, _ = cv2.fisheye.projectPoints(front[:, None, :], np.zeros(3), np.zeros(3), K, D)
    ours, _ = model.project(front, within_image=False)
    np.testing.assert_allclose(ours, ref[:, 0, :], rtol=0, atol=1e-8)
    # undistortPoints gives (x/z, y/z) of the ray: our lift's
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    inner = ours[front[:, 2] > 0.5]
    norm = cv2.fisheye.undistortPoints(inner[:, None, :], K, D, criteria=crit)[:, 0, :]
    b = model.lift(inner)
    np.testing.assert_allclose(b[:, :2] / b[:, 2:], norm, rtol=0, atol=1e-8)


@pytest.mark.parametrize("model", _models(), ids=repr)
def test_lift_inverts_project_on_the_valid_region(model):
    pts = _units(20000, 4)
    for backend in ("numpy", "numba"):
        px, ok = model.project(pts, within_image=False, backend=backend)
        assert 0.3 < ok.mean() <= 1.0
        assert np.isnan(px[~ok]).all()
        back = model.lift(px[ok], backend=backend)
        np.testing.assert_allclose(back, pts[ok], rtol=0, atol=1e-9)


@pytest.mark.parametrize("model", _models(), ids=repr)
def test_numba_kernels_give_the_numpy_results(model):
    pts = _units(5000, 5) * np.random.default_rng(6).uniform(0.1, 10, size=(5000, 1))
    pts[:3] = [[0.0, 0.0, 0.0], [np.inf, 0.0, 1.0], [0.0, 0.0, 1.0]]
    p_np, ok_np = model.project(pts, within_image=False, backend="numpy")
    p_nb, ok_nb = model.project(pts, within_image=False, backend="numba")
    np.testing.assert_array_equal(ok_np, ok_nb)
    np.testing.assert_allclose(p_nb, p_np, rtol=0, atol=1e-9)
    assert not ok_np[0] and not ok_np[1] and ok_np[2]
    np.testing.assert_allclose(p_np[2], CENTER, atol=1e-12)  # the axis: the principal point
    px = np.random.default_rng(7).uniform(-3000, 4000, size=(5000, 2))
    b_np, b_nb = model.lift(px, backend="numpy"), model.lift(px, backend="numba")
    np.testing.assert_array_equal(np.isnan(b_np), np.isnan(b_nb))
    np.testing.assert_allclose(b_nb, b_np, rtol=0, atol=1e-12)
    ok = ~np.isnan(b_np[:, 0])
    np.testing.assert_allclose(np.linalg.norm(b_np[ok], axis=1), 1.0, atol=1e-12)


def test_eucm_with_beta_one_and_ds_with_alpha_zero_are_the_unified_model():
    """EUCM with beta = 1 is the unified model with xi = alpha / (1 - alpha) and f / (1 - alpha);
    the double sphere with alpha = 0 is the unified model with its xi (Usenko et al., sec. 3)."""
    pts = _units(4000, 8)
    alpha = 0.6
    eucm = EucmModel(SIZE, alpha, 1.0, FOCAL, CENTER)
    omni = OmniModel(SIZE, alpha / (1 - alpha), [f / (1 - alpha) for f in FOCAL], CENTER)
    for a, b in ((eucm, omni), (DoubleSphereModel(SIZE, 0.8, 0.0, FOCAL, CENTER), None)):
        b = b or OmniModel(SIZE, 0.8, FOCAL, CENTER)
        pa, oka = a.project(pts, within_image=False)
        pb, okb = b.project(pts, within_image=False)
        both = oka & okb  # (the double sphere's Omega is smaller than the unified model's)
        assert both.sum() > 0.8 * okb.sum()
        np.testing.assert_allclose(pa[both], pb[both], rtol=0, atol=1e-8)


def test_the_validity_boundaries():
    """Points just inside the published Omega project, just outside do not; pixels beyond the
    largest liftable radius have no ray."""
    for xi, alpha in DS:
        m = DoubleSphereModel(SIZE, xi, alpha, FOCAL, CENTER)
        for s, expect in ((1 - 1e-6, True), (1 + 1e-6, False)):
            z = -m.w2 * s  # on the unit sphere: z / |X| = -w2 s
            if abs(z) >= 1.0:
                continue  # w2 = 1: every direction but straight back is valid
            p = np.array([[math.sqrt(1 - z * z), 0.0, z]])
            assert bool(m.project(p, within_image=False)[1][0]) == expect, (xi, alpha, s)
    for alpha, beta in EUCM:
        m = EucmModel(SIZE, alpha, beta, FOCAL, CENTER)
        w = m.w
        # z = -w d with d^2 = beta r^2 + z^2, r = 1: z^2 (1 - w^2) = w^2 beta
        z = -w * math.sqrt(beta / (1 - w * w)) if w < 1 else None
        if z is None:
            continue
        for s, expect in ((1 - 1e-6, True), (1 + 1e-6, False)):
            ok = m.project(np.array([[1.0, 0.0, z * s]]), within_image=False)[1][0]
            assert bool(ok) == expect, (alpha, beta, s)
        if m.r2_max < math.inf:
            r = math.sqrt(m.r2_max) * FOCAL[0]
            px = np.array([[CENTER[0] + r * 0.999, CENTER[1]], [CENTER[0] + r * 1.001, CENTER[1]]])
            b = m.lift(px)
            assert np.isfinite(b[0]).all() and np.isnan(b[1]).all()
    k = (0.0, 0.0, 0.0, -0.001)  # d'(theta) = 1 - 0.009 theta^8: stops increasing at ~1.80 rad
    m = KannalaBrandtModel(SIZE, FOCAL, CENTER, k)
    assert m.theta_max == pytest.approx((1 / 0.009) ** (1 / 8) * (1 - 1e-3))
    assert kb_theta_max((0.0, 0.0, 0.0, 0.0)) == pytest.approx(math.pi * (1 - 1e-3))
    t = m.theta_max
    inside = np.array([[math.sin(t - 1e-6), 0.0, math.cos(t - 1e-6)]])
    outside = np.array([[math.sin(t + 1e-6), 0.0, math.cos(t + 1e-6)]])
    assert m.project(inside, within_image=False)[1][0]
    assert not m.project(outside, within_image=False)[1][0]
    far = np.array([[CENTER[0] + FOCAL[0] * m.rd_max * 1.001, CENTER[1]]])
    assert np.isnan(m.lift(far)).all()


def test_input_checks():
    with pytest.raises(ValueError, match="alpha"):
        DoubleSphereModel(SIZE, 0.1, 1.0, FOCAL, CENTER)
    with pytest.raises(ValueError, match="alpha"):
        EucmModel(SIZE, -0.1, 1.0, FOCAL, CENTER)
    with pytest.raises(ValueError, match="beta"):
        EucmModel(SIZE, 0.5, 0.0, FOCAL, CENTER)
    with pytest.raises(ValueError, match="focal"):
        KannalaBrandtModel(SIZE, (0.0, 1.0), CENTER)
    with pytest.raises(ValueError, match="finite"):
        KannalaBrandtModel(SIZE, FOCAL, CENTER, (np.nan, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="4 values"):
        KannalaBrandtModel(SIZE, FOCAL, CENTER, (0.0, 0.0))
