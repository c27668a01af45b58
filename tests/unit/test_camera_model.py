"""Camera models: round trips (hypothesis), validity, numba == numpy, independent references."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal.calibration import load_calibration
from hal.camera_model import (
    OcamModel,
    OmniModel,
    diamond_angle,
    fold_radius,
    radial_fold_r2,
)

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "calib"
HUGE = (100_000, 100_000)  # an image large enough that only the field of view limits validity
MEI_CROP = (1230, 1000)  # outdoor_mei.yaml applies to img[80:, 310:1540]


def fov_points(xi: float, zs: np.ndarray, phi: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Points with ``z/|X| = zs`` at azimuth ``phi`` and distance ``scale``."""
    rho = np.sqrt(1.0 - zs * zs)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), zs], axis=1) * scale[:, None]


def valid_zs(xi: float, u: np.ndarray, margin: float) -> np.ndarray:
    """Map u in [0, 1] onto the valid range of z/|X|, ``margin`` inside the boundary."""
    bound = xi if xi <= 1.0 else 1.0 / xi
    lo = -bound + margin
    return lo + (1.0 - lo) * u


xis = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 4.0))


@settings(max_examples=60, deadline=None)
@given(
    xi=xis,
    seed=st.integers(0, 2**31 - 1),
    margin=st.sampled_from([1e-5, 1e-3, 0.1]),
    atol_rim=st.just(1e-9),
)
def test_lift_inverts_project_without_distortion(xi, seed, margin, atol_rim):
    """lift(project(X)) == X/|X| to 1e-9 over the whole field of view.

    For xi > 1 the rim z/|X| = -1/xi is a fold (the ray is tangent to the sphere): a rounding
    error e of the pixel becomes e / delta in z at a distance delta from the rim. So the 1e-9 holds
    down to delta = 1e-5 (sampled); test_lift_near_the_rim covers delta = 1e-8.
    """
    rng = np.random.default_rng(seed)
    n = 400
    u = rng.random(n)
    u[:20] = 0.0  # right at the margin from the boundary (the rim for xi > 1)
    zs = valid_zs(xi, u, margin)
    pts = fov_points(xi, zs, rng.uniform(-np.pi, np.pi, n), rng.uniform(1e-3, 1e3, n))
    model = OmniModel(HUGE, xi, (300.0, 310.0), (640.0, 512.0), skew=0.7)
    for backend in ("numpy", "numba"):
        px, ok = model.project(pts, within_image=False, backend=backend)
        assert ok.all()
        back = model.lift(px, backend=backend)
        expect = pts / np.linalg.norm(pts, axis=1, keepdims=True)
        np.testing.assert_allclose(back, expect, rtol=0, atol=atol_rim)


@pytest.mark.parametrize("xi", [1.0001, 1.5, 3.0])
def test_lift_near_the_rim(xi):
    """1e-8 from the rim (xi > 1) the round trip still holds to 1e-6 (fold conditioning)."""
    rng = np.random.default_rng(1)
    zs = np.full(500, -1.0 / xi + 1e-8)
    pts = fov_points(xi, zs, rng.uniform(-np.pi, np.pi, 500), np.ones(500))
    model = OmniModel(HUGE, xi, (300.0, 310.0), (640.0, 512.0))
    px, ok = model.project(pts, within_image=False)
    assert ok.all()
    back = model.lift(px)
    assert np.isfinite(back).all()
    np.testing.assert_allclose(back, pts, rtol=0, atol=1e-6)


distortions = st.tuples(
    st.floats(-0.4, 0.4), st.floats(-0.2, 0.8), st.floats(-0.03, 0.03), st.floats(-0.03, 0.03)
)


@settings(max_examples=60, deadline=None)
@given(xi=xis, dist=distortions, seed=st.integers(0, 2**31 - 1))
def test_project_inverts_lift_with_distortion(xi, dist, seed):
    """For every valid point: lift(project(X)) == X and project(lift(u)) within 1e-6 px."""
    rng = np.random.default_rng(seed)
    n = 400
    # a 100000 px wide image: pixel doubles keep 1e-11 px resolution; beyond it the 1e-6 px
    # target is below the resolution of a double (a pinhole at 89.9999 deg lands at 1e30 px)
    model = OmniModel(HUGE, xi, (400.0, 390.0), (50_000.0, 50_000.0), dist, skew=0.3)
    # sample the valid region: up to the FOV edge, and up to the fold of the distortion
    zs = valid_zs(xi, rng.random(n), 1e-6)
    pts = fov_points(xi, zs, rng.uniform(-np.pi, np.pi, n), np.ones(n))
    pixels, ok = model.project(pts)
    pixels, pts = pixels[ok], pts[ok]
    assert len(pixels) > 0
    for backend in ("numpy", "numba"):
        bearings = model.lift(pixels, backend=backend)
        # every valid point has a ray (a point past a fold of the distortion is not valid)
        assert np.isfinite(bearings).all(), model
        # 1e-6 rather than 1e-9: zs 1e-6 from the rim (xi > 1) amplifies rounding (see above)
        np.testing.assert_allclose(bearings, pts, rtol=0, atol=1e-6, err_msg=repr(model))
        again, ok2 = model.project(bearings, within_image=False, backend=backend)
        assert ok2.all()
        err = np.linalg.norm(again - pixels, axis=1)
        assert err.max() < 1e-6, (err.max(), model)


#: a near-critical distortion (review finding): with these tangential terms the Jacobian
#: determinant dips below 0 on a crescent at |m| ~ 0.97 in some directions only, and is positive
#: again beyond it, where the old per-point check called points valid that lift cannot return
NEAR_CRITICAL = (-0.377, 0.065, -0.029, -0.025)


def sphere_points(xi: float, m: np.ndarray) -> np.ndarray:
    """Unit bearings whose undistorted normalised coordinates are ``m`` (N, 2)."""
    r2 = np.sum(m * m, axis=1)
    f = (xi + np.sqrt(1.0 + (1.0 - xi * xi) * r2)) / (r2 + 1.0)
    return np.stack([f * m[:, 0], f * m[:, 1], f - xi], axis=1)


@pytest.mark.parametrize("xi", [0.0, 0.9])
def test_points_past_a_fold_of_the_distortion_are_invalid(xi):
    """Around the fold of a near-critical distortion: valid iff lift gives the point back."""
    model = OmniModel(HUGE, xi, (400.0, 390.0), (50_000.0, 50_000.0), NEAR_CRITICAL, skew=0.3)
    rng = np.random.default_rng(2)
    n = 20_000
    ang = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(0.85, 1.4, n)  # the fold is at 0.97 .. 1.31 where there is one
    m = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    pts = sphere_points(xi, m)
    fold = fold_radius(NEAR_CRITICAL, ang)
    near = np.min([fold_radius(NEAR_CRITICAL, ang + d) for d in (-0.015, 0.0, 0.015)], axis=0)
    assert np.isinf(fold).any() and (r >= fold).sum() > 1000  # the test covers both sides
    for backend in ("numpy", "numba"):
        px, ok = model.project(pts, within_image=False, backend=backend)
        assert not ok[r >= fold].any()  # never past the first fold on the way out
        # and nothing lost well before the fold anywhere within a table cell (< 0.015 rad)
        assert ok[r < 0.99 * near].all()
        bearings = model.lift(px[ok], backend=backend)
        assert np.isfinite(bearings).all()
        np.testing.assert_allclose(bearings, pts[ok], rtol=0, atol=1e-9)
        again, ok2 = model.project(bearings, within_image=False, backend=backend)
        assert ok2.all()
        assert np.abs(again - px[ok]).max() < 1e-6


def test_safe_radius_table_is_conservative_between_its_samples():
    """The per-cell safe radius never exceeds the exact fold radius at any angle in the cell."""
    model = OmniModel(HUGE, 0.0, (400.0, 390.0), (0.0, 0.0), NEAR_CRITICAL)
    theta = np.random.default_rng(4).uniform(-np.pi, np.pi, 50_000)
    cells = model.safe_r2.shape[0]
    p = diamond_angle(np.cos(theta), np.sin(theta))
    j = np.minimum((p * (cells / 4)).astype(int), cells - 1)
    exact = fold_radius(NEAR_CRITICAL, theta)
    assert np.isfinite(exact).any() and np.isinf(exact).any()  # a fold in some directions only
    assert (np.sqrt(model.safe_r2[j]) <= exact).all()
    # the polynomial root is the fold: the Jacobian determinant changes sign there
    t = theta[np.isfinite(exact)][:100]
    rf = exact[np.isfinite(exact)][:100]
    for scale, sign in ((0.999, 1.0), (1.001, -1.0)):
        x, y = scale * rf * np.cos(t), scale * rf * np.sin(t)
        r2 = x * x + y * y
        rad = 1 + NEAR_CRITICAL[0] * r2 + NEAR_CRITICAL[1] * r2 * r2
        assert (sign * model._jacobian_det(x, y, r2, rad) > 0).all()


def test_round_trip_over_the_real_mei_image(shared_data):
    """Every pixel of the real Mei calibration's image: NaN or re-projected within 1e-6 px."""
    model = load_calibration(
        shared_data / "catadioptric" / "outdoor_mei.yaml", size=MEI_CROP
    ).camera_model()
    v, u = np.mgrid[0 : MEI_CROP[1] : 3, 0 : MEI_CROP[0] : 3]
    px = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    bearings = model.lift(px)
    good = np.isfinite(bearings[:, 0])
    # the mirror ring (r <= ~480 px around the centre, measured) lies inside the lifted region
    r = np.hypot(px[:, 0] - 616.8, px[:, 1] - 518.8)
    assert good[r < 480].all()
    again, ok = model.project(bearings[good])
    assert ok.all()
    assert np.abs(again - px[good]).max() < 1e-6


def test_validity_rules():
    pinhole = OmniModel((640, 480), 0.0, (500.0, 500.0), (320.0, 240.0))
    pts = np.array([[0, 0, 1], [0, 0, 0], [1, 0, 0], [0, 0, -1], [np.nan, 0, 1], [0, 0, np.inf]])
    px, ok = pinhole.project(pts, within_image=False)
    assert ok.tolist() == [True, False, False, False, False, False]
    assert np.isnan(px[1:]).all()  # never garbage for invalid points
    # xi > 1: valid iff z/|X| > -1/xi; pixels outside the mirror's image have no ray
    xi = 1.5
    omni = OmniModel((1000, 1000), xi, (300.0, 300.0), (500.0, 500.0))
    z = np.array([-1 / xi + 1e-4, -1 / xi - 1e-4, -0.9])
    _, ok = omni.project(fov_points(xi, z, np.zeros(3), np.ones(3)), within_image=False)
    assert ok.tolist() == [True, False, False]
    r_edge = 300.0 / math.sqrt(xi * xi - 1.0)  # tangent ray: |m|^2 = 1 / (xi^2 - 1)
    b = omni.lift(np.array([[500.0 + r_edge - 1e-3, 500.0], [500.0 + r_edge + 1e-3, 500.0]]))
    assert np.isfinite(b[0]).all() and np.isnan(b[1]).all()
    assert b[0, 2] == pytest.approx(-1 / xi, abs=1e-2)  # sqrt-like near the fold
    # within_image (default): a point seen by the model but outside the image is invalid
    px, ok = pinhole.project(np.array([[1.0, 0.0, 1.0], [0.1, 0.0, 1.0]]))
    assert ok.tolist() == [False, True] and np.isnan(px[0]).all()


def test_distortion_fold_is_outside_the_field_of_view():
    k1, k2 = -0.3, 0.02
    s = radial_fold_r2(k1, k2)
    r = math.sqrt(s)
    assert 1 + 3 * k1 * s + 5 * k2 * s * s == pytest.approx(0.0, abs=1e-12)
    model = OmniModel(HUGE, 0.0, (100.0, 100.0), (0.0, 0.0), (k1, k2, 0.0, 0.0))
    _, ok = model.project(np.array([[0.99 * r, 0, 1], [1.01 * r, 0, 1]]), within_image=False)
    assert ok.tolist() == [True, False]
    assert radial_fold_r2(0.1, 0.05) == math.inf
    # without tangential terms the fold of the Jacobian is the radial turning point
    np.testing.assert_allclose(fold_radius((k1, k2, 0.0, 0.0), np.linspace(0, 6, 50)), r, rtol=1e-9)


def _assert_numba_equals_numpy(models) -> None:
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(5000, 3))
    pts[:5] = [[0, 0, 0], [np.nan, 1, 1], [0, 0, -1], [0, 0, 1], [np.inf, 0, 1]]
    px = rng.uniform(-200, 1500, size=(5000, 2))
    px[:2] = [[np.nan, 3.0], [616.83, 518.76]]
    for model in models:
        p_np, ok_np = model.project(pts, backend="numpy")
        p_nb, ok_nb = model.project(pts, backend="numba")
        np.testing.assert_array_equal(ok_np, ok_nb)
        np.testing.assert_allclose(p_nb, p_np, rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            model.lift(px, backend="numba"), model.lift(px, backend="numpy"), rtol=0, atol=1e-12
        )


def test_numba_kernels_give_the_numpy_results():
    # synthetic models only (no ../shared): a Mei omni camera with distortion (the repo's Kalibr
    # fixture), a distorted pinhole, a distortion with a fold inside the image, and an OCam one
    # (the repo's TOML fixture)
    _assert_numba_equals_numpy(
        [
            load_calibration(FIXTURES / "kalibr_camchain_omni.yaml").camera_model(),
            OmniModel((640, 480), 0.0, (500.0, 501.0), (320.0, 240.0), (-0.28, 0.07, 1e-3, -2e-3)),
            OmniModel((1280, 1024), 1.2, (340.0, 338.0), (640.0, 510.0), (-0.4, 0.05, 2e-3, 0.0)),
            load_calibration(FIXTURES / "omnihelm_ocam.toml").camera_model(),
        ]
    )


def test_numba_kernels_give_the_numpy_results_on_the_real_calibrations(shared_data):
    cat = shared_data / "catadioptric"
    _assert_numba_equals_numpy(
        [
            load_calibration(cat / "outdoor_mei.yaml", size=MEI_CROP).camera_model(),
            load_calibration(cat / "indoor_lab_calib_results_ocamcalib.txt").camera_model(),
        ]
    )


def test_numpy_and_numba_paths_share_their_constants():
    """The constants are written twice (the kernels' module must not import camera_model: the
    numba cache only tracks its own file); if one copy changes, both paths must."""
    from hal import camera_kernels, camera_model

    names = ("MAX_NEWTON_ITERATIONS", "NEWTON_TOLERANCE", "RIM_TOLERANCE", "MAX_STEP_HALVINGS")
    for name in (*names, "KB_ITERATIONS"):
        assert getattr(camera_model, name) == getattr(camera_kernels, name), name


def test_input_checks():
    model = OmniModel((10, 10), 1.0, (5.0, 5.0), (5.0, 5.0))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        model.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        model.lift(np.zeros(4))
    with pytest.raises(ValueError, match="focal"):
        OmniModel((10, 10), 1.0, (0.0, 5.0), (5.0, 5.0))
    with pytest.raises(ValueError, match="xi"):
        OmniModel((10, 10), -0.1, (5.0, 5.0), (5.0, 5.0))
    assert model.lift(np.zeros((0, 2))).shape == (0, 3)


# ---------------------------------------------------------------- independent references
def opencv_omnidir_project(X, K, D, xi):
    """cv::omnidir::projectPoints, written from its published equations (one point)."""
    norm = math.sqrt(sum(c * c for c in X))
    xs, ys, zs = (c / norm for c in X)
    xu, yu = xs / (zs + xi), ys / (zs + xi)
    k1, k2, p1, p2 = D
    r2 = xu * xu + yu * yu
    r4 = r2 * r2
    xd = xu * (1 + k1 * r2 + k2 * r4) + 2 * p1 * xu * yu + p2 * (r2 + 2 * xu * xu)
    yd = yu * (1 + k1 * r2 + k2 * r4) + p1 * (r2 + 2 * yu * yu) + 2 * p2 * xu * yu
    fx, s, cx, fy, cy = K[0][0], K[0][1], K[0][2], K[1][1], K[1][2]
    return fx * xd + s * yd + cx, fy * yd + cy


def opencv_omnidir_undistort(u, v, K, D, xi, iterations=200):
    """cv::omnidir::undistortPoints (fixed-point distortion removal), then onto the sphere."""
    fx, s, cx, fy, cy = K[0][0], K[0][1], K[0][2], K[1][1], K[1][2]
    k1, k2, p1, p2 = D
    ppx = (u * fy - cx * fy - s * (v - cy)) / (fx * fy)
    ppy = (v - cy) / fy
    pux, puy = ppx, ppy
    for _ in range(iterations):
        r2 = pux * pux + puy * puy
        r4 = r2 * r2
        den = 1 + k1 * r2 + k2 * r4
        pux, puy = (
            (ppx - 2 * p1 * pux * puy - p2 * (r2 + 2 * pux * pux)) / den,
            (ppy - 2 * p2 * pux * puy - p1 * (r2 + 2 * puy * puy)) / den,
        )
    r2 = pux * pux + puy * puy
    a, b, c = r2 + 1, 2 * xi * r2, r2 * xi * xi - 1
    zs = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    return pux * (zs + xi), puy * (zs + xi), zs


def test_agrees_with_opencv_omnidir_equations_on_the_real_mei_calibration(shared_data):
    import yaml

    doc = yaml.safe_load((shared_data / "catadioptric" / "outdoor_mei.yaml").read_text())
    K = np.array(doc["K"]).reshape(3, 3).tolist()
    D = doc["D"]
    xi = doc["Xi"][0]
    model = load_calibration(
        shared_data / "catadioptric" / "outdoor_mei.yaml", size=MEI_CROP
    ).camera_model()
    rng = np.random.default_rng(3)
    zs = valid_zs(xi, rng.random(300), 0.05)
    pts = fov_points(xi, zs, rng.uniform(-np.pi, np.pi, 300), rng.uniform(0.5, 20, 300))
    ours, ok = model.project(pts, within_image=False)
    assert ok.all()
    ref = np.array([opencv_omnidir_project(p, K, D, xi) for p in pts])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    # lift on pixels of the mirror ring (where the reference's fixed point converges)
    ang = rng.uniform(-np.pi, np.pi, 300)
    rad = rng.uniform(0, 440, 300)
    px = np.stack([616.83 + rad * np.cos(ang), 518.76 + rad * np.sin(ang)], axis=1)
    ref_b = np.array([opencv_omnidir_undistort(u, v, K, D, xi) for u, v in px])
    np.testing.assert_allclose(model.lift(px), ref_b, rtol=0, atol=1e-9)


def ocamcalib_cam2world(point2d, ocam):
    """OCamCalib's cam2world (ocam_functions.cpp), transcribed: point2d = (row, column)."""
    pol, xc, yc, c, d, e = ocam["pol"], ocam["xc"], ocam["yc"], ocam["c"], ocam["d"], ocam["e"]
    invdet = 1 / (c - d * e)
    xp = invdet * ((point2d[0] - xc) - d * (point2d[1] - yc))
    yp = invdet * (-e * (point2d[0] - xc) + c * (point2d[1] - yc))
    r = math.sqrt(xp * xp + yp * yp)
    zp = sum(a * r**i for i, a in enumerate(pol))
    n = math.sqrt(xp * xp + yp * yp + zp * zp)
    return xp / n, yp / n, zp / n


def ocamcalib_world2cam(point3d, ocam):
    """OCamCalib's world2cam, transcribed: returns (row, column)."""
    inv, xc, yc, c, d, e = ocam["invpol"], ocam["xc"], ocam["yc"], ocam["c"], ocam["d"], ocam["e"]
    norm = math.sqrt(point3d[0] ** 2 + point3d[1] ** 2)
    theta = math.atan(point3d[2] / norm)
    rho = sum(b * theta**i for i, b in enumerate(inv))
    x, y = point3d[0] / norm * rho, point3d[1] / norm * rho
    return x * c + y * d + xc, x * e + y + yc


def read_ocamcalib_txt(path):
    rows = [ln.split() for ln in path.read_text().splitlines() if ln.strip() and ln[0] != "#"]
    pol = [float(x) for x in rows[0][1:]]
    inv = [float(x) for x in rows[1][1:]]
    xc, yc = (float(x) for x in rows[2])
    c, d, e = (float(x) for x in rows[3])
    return {"pol": pol, "invpol": inv, "xc": xc, "yc": yc, "c": c, "d": d, "e": e}


def test_ocam_agrees_with_ocamcalib_functions_on_the_real_file(shared_data):
    path = shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt"
    ocam = read_ocamcalib_txt(path)
    model = load_calibration(path).camera_model()
    assert isinstance(model, OcamModel)
    assert model.size == (1300, 1080)  # the crop img[:, 300:1600] of the 1920x1080 image
    rng = np.random.default_rng(5)
    ang = rng.uniform(-np.pi, np.pi, 400)
    rad = rng.uniform(1, 600, 400)  # the ROI of the file: 235..600 px
    px = np.stack([674.3 + rad * np.cos(ang), 545.9 + rad * np.sin(ang)], axis=1)
    ours = model.lift(px)
    # ours = (column, row, -z) of OCamCalib's (row, column, z)
    ref = np.array([ocamcalib_cam2world((v, u), ocam) for u, v in px])
    np.testing.assert_allclose(ours, ref[:, [1, 0, 2]] * [1, 1, -1], rtol=0, atol=1e-12)
    pts = ours * rng.uniform(0.5, 5.0, (400, 1))
    proj, ok = model.project(pts, within_image=False)
    assert ok.all()
    ref_px = np.array([ocamcalib_world2cam((y, x, -z), ocam) for x, y, z in pts])
    np.testing.assert_allclose(proj, ref_px[:, [1, 0]], rtol=0, atol=1e-9)
    # the file's two polynomials invert each other to 0.04 px (measured over the whole image)
    err = np.linalg.norm(proj - px, axis=1)
    assert err.max() < 0.05, err.max()
    # the centre (row xc, column yc) is the optical axis
    centre = model.lift(np.array([[ocam["yc"], ocam["xc"]]]))
    np.testing.assert_allclose(centre, [[0.0, 0.0, 1.0]], atol=1e-12)
    # beyond the image corners the polynomial is not used
    assert np.isnan(model.lift(np.array([[5000.0, 5000.0]]))).all()


def test_mei_and_scaramuzza_calibrations_of_the_same_image_agree(shared_data):
    """Two independent calibrations of outdoor_catadioptric (same crop): same rays, roughly."""
    cat = shared_data / "catadioptric"
    mei = load_calibration(cat / "outdoor_mei.yaml", size=MEI_CROP).camera_model()
    ocam = load_calibration(cat / "outdoor_scaramuzza.yaml").camera_model()
    rng = np.random.default_rng(11)
    ang = rng.uniform(-np.pi, np.pi, 500)
    rad = rng.uniform(240, 460, 500)  # the useful ring of that image
    px = np.stack([612 + rad * np.cos(ang), 505 + rad * np.sin(ang)], axis=1)
    a, b = mei.lift(px), ocam.lift(px)

    def median_deg(u, v):
        return np.median(np.degrees(np.arccos(np.clip(np.sum(u * v, axis=1), -1, 1))))

    # measured: 3.7 deg median (the two principal points differ by 30 px); with OCamCalib's
    # (row, column) read the other way round the rays would be 85 deg apart
    assert median_deg(a, b) < 5.0
    assert median_deg(a, b[:, [1, 0, 2]]) > 45.0
