"""``omnihelm calib camera``: Jacobians, the simulated board, the initial estimate, the
refinement and the command, with the simulator's truth (small sizes; the full targets are
measured by ``python -m tools.calib_targets``)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from hal.calibration import Calibration, MirrorRing, load_calibration
from hal.camera_kernels import OMNI_JACOBIAN_PARAMS
from hal.camera_model import omni_project_jacobian
from pipeline.calibration.board import Detection, board_points, find_corners, parse_pattern
from pipeline.calibration.camera import (
    _omni_result,
    calibrate_camera,
    fix_unobservable,
    model_difference,
    refine_from_starts,
)
from pipeline.calibration.mei_init import initial_estimate, lift_parabolic, line_gamma
from pipeline.calibration.refine import refine_omni
from pipeline.calibration.scaramuzza import linear_ocam
from sim.checkerboard import Board, BoardRenderer, board_views, held_poses
from sim.session import default_calibration

MEI_K = [470.0, 460.0, 617.0, 519.0, 0.93, 1.52, -0.15, 0.67, -0.0196, -0.0054]


def _distorted() -> Calibration:
    """xi 1.32 with radial-tangential distortion (calib bench's example), at half size."""
    return Calibration(
        "omni",
        (640, 512),
        (322.3, 260.2),
        focal=(173.4, 173.4),
        xi=1.3217,
        distortion=(0.0731, 0.0754, 0.0006, -0.0010),
        mirror=MirrorRing((322.3, 260.2), (60.0, 235.0)),
    )


def test_the_jacobians_are_the_derivatives_of_the_projection() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(40, 3))
    pts[:, 2] = 0.3 * np.abs(pts[:, 2])
    k = np.array(MEI_K)
    pix, d_k, d_p, ok = omni_project_jacobian(pts, k)
    assert ok.all()
    calib = Calibration(
        "omni", (1230, 1000), k[2:4], focal=k[:2], xi=k[5], distortion=k[6:], skew=k[4]
    )
    ref, _ = calib.camera_model().project(pts, within_image=False)
    np.testing.assert_allclose(pix, ref, atol=1e-9)
    eps = 1e-6
    for j in range(10):
        hi, lo = k.copy(), k.copy()
        hi[j] += eps
        lo[j] -= eps
        num = (omni_project_jacobian(pts, hi)[0] - omni_project_jacobian(pts, lo)[0]) / (2 * eps)
        np.testing.assert_allclose(d_k[:, :, j], num, atol=1e-5, err_msg=OMNI_JACOBIAN_PARAMS[j])
    for j in range(3):
        hi, lo = pts.copy(), pts.copy()
        hi[:, j] += eps
        lo[:, j] -= eps
        num = (omni_project_jacobian(hi, k)[0] - omni_project_jacobian(lo, k)[0]) / (2 * eps)
        np.testing.assert_allclose(d_p[:, :, j], num, atol=1e-4)
    with pytest.raises(ValueError, match="10 finite"):
        omni_project_jacobian(pts, k[:9])


def test_held_boards_lie_on_the_ring_and_their_corners_are_the_projection() -> None:
    calib = default_calibration("omni")
    board = Board(8, 6, 0.06)
    poses = held_poses(board, calib, 6, np.random.default_rng(1))
    ring = calib.mirror
    azimuths = []
    for R, t in poses:
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        centre = R @ board.centre() + t
        assert 0.3 <= np.linalg.norm(centre) <= 1.5
        # facing the camera within the tilt: the board's z along the ray to its centre
        cos = float(R[:, 2] @ centre / np.linalg.norm(centre))
        assert cos >= np.cos(np.radians(50.0)) - 1e-9
        pix, ok = calib.camera_model().project(board.corners() @ R.T + t)
        assert ok.all() and ring.contains(pix[:, 0], pix[:, 1]).all()
        c = pix.mean(axis=0) - ring.center
        azimuths.append(np.arctan2(c[1], c[0]))
    # all round the mirror: no half of the circle without a board
    gaps = np.diff(np.sort(np.mod(azimuths, 2 * np.pi)))
    assert max(gaps.max(), 2 * np.pi - np.ptp(np.mod(azimuths, 2 * np.pi))) < np.pi
    view = BoardRenderer(calib, board).render(*poses[0], noise_sigma=0.0)
    assert view.image.shape == (480, 640) and view.image.dtype == np.uint8
    ref, _ = calib.camera_model().project(board.corners() @ poses[0][0].T + poses[0][1])
    np.testing.assert_allclose(view.corners, ref)
    # the white paper is bright, the ink dark, where the truth says
    u, v = np.rint(view.corners.mean(axis=0)).astype(int)
    assert view.image[v, u] != view.image[0, 0]


def test_the_line_gamma_of_a_parabolic_line_image_is_exact() -> None:
    gamma, centre = 210.0, (320.0, 240.0)
    # a 3-D line seen through xi = 1: points on a plane through the centre, normal n
    n = np.array([0.3, -0.2, 0.9])
    d = np.cross(n, [1.0, 0.0, 0.0])
    p0 = np.cross(n, d) * 0.5 + np.array([0.0, 0.0, 0.0])
    pts3 = p0[None] + np.linspace(-2, 2, 9)[:, None] * d[None]
    s = pts3 / np.linalg.norm(pts3, axis=1, keepdims=True)
    px = np.stack([gamma * s[:, 0] / (s[:, 2] + 1), gamma * s[:, 1] / (s[:, 2] + 1)], axis=1)
    px += centre
    assert line_gamma(px, centre) == pytest.approx(gamma**2, rel=1e-9)
    rays = lift_parabolic(px, gamma, centre)
    np.testing.assert_allclose(np.abs(rays @ n / np.linalg.norm(n)), 0.0, atol=1e-9)


@pytest.mark.parametrize("which", ["helmet", "distorted"])
def test_init_and_refinement_recover_the_truth_from_exact_corners(which: str) -> None:
    calib = default_calibration("omni") if which == "helmet" else _distorted()
    board = Board(8, 6, 0.05)
    rng = np.random.default_rng(5)
    model = calib.camera_model()
    P = board.corners()
    corners = [
        model.project(P @ R.T + t, within_image=False)[0] + rng.normal(0, 0.01, (48, 2))
        for R, t in held_poses(board, calib, 14, rng)
    ]
    gamma, poses = initial_estimate(P, corners, (8, 6), calib.mirror.center)
    fit = refine_from_starts(P, corners, gamma, calib.mirror.center, poses)
    dets = [Detection(str(i), c) for i, c in enumerate(corners)]
    found = _omni_result(fit, dets, dets, calib.size, calib.mirror).calibration
    assert fit.rms_all < 0.03
    assert np.hypot(*np.subtract(found.center, calib.center)) < 0.5
    # the same bearings to the same pixels over the ring
    assert model_difference(calib, found) < 0.1
    assert np.all(fit.std > 0)
    assert abs(found.focal[0] / calib.focal[0] - 1) < 0.005
    assert abs(found.xi / calib.xi - 1) < 0.01


def _noisy_corners(calib, board, n, sigma, seed):
    rng = np.random.default_rng(seed)
    P = board.corners()
    poses = held_poses(board, calib, n, rng)
    model = calib.camera_model()
    corners = [
        model.project(P @ R.T + t, within_image=False)[0] + rng.normal(0, sigma, (P.shape[0], 2))
        for R, t in poses
    ]
    k = np.array([*calib.focal, *calib.center, calib.skew, calib.xi, *calib.distortion])
    return P, corners, k, poses


def test_terms_the_corners_cannot_see_are_held_and_the_focal_found() -> None:
    # the helmet's 640x480 (no distortion), corners to 0.3 px: every term free, focal, xi and
    # k1 wander along their valley; held, the focal and xi are found
    calib = default_calibration("omni")
    P, corners, k, poses = _noisy_corners(calib, Board(8, 6, 0.06), 16, 0.3, 1)
    free = refine_omni(P, corners, k, poses)
    held = fix_unobservable(P, corners, free)
    names = list(OMNI_JACOBIAN_PARAMS)
    for n in ("skew", "k1", "k2"):
        assert held.intrinsics[names.index(n)] == 0.0 and held.std[names.index(n)] == 0.0, n
    # the valley (what the rule is for): the free focal's std is several % of it, held a tenth
    # of that, and the held focal within 3 of its std of the truth
    assert free.std[0] > 0.02 * k[0] and held.std[0] < 0.005 * k[0]
    assert abs(held.intrinsics[0] - k[0]) < 3 * held.std[0]
    assert abs(held.intrinsics[5] / k[5] - 1) < 0.01
    assert held.rms_all <= 1.01 * free.rms_all


def test_distortion_the_corners_see_is_kept() -> None:
    calib = _distorted()
    P, corners, k, poses = _noisy_corners(calib, Board(8, 6, 0.05), 16, 0.1, 2)
    fit = fix_unobservable(P, corners, refine_omni(P, corners, k, poses))
    names = list(OMNI_JACOBIAN_PARAMS)
    for n in ("k1", "k2"):
        i = names.index(n)
        assert fit.std[i] > 0 and fit.intrinsics[i] == pytest.approx(k[i], abs=3 * fit.std[i])
    assert fit.intrinsics[names.index("skew")] == 0.0


def test_scaramuzza_linear_estimate_fits_an_ocam_camera(shared_data) -> None:
    calib = load_calibration(
        shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt"
    )
    w, h = calib.size
    calib = calib.with_mirror(MirrorRing(calib.center, (0.15 * h, 0.45 * h)))
    board = Board(8, 6, 0.05)
    rng = np.random.default_rng(2)
    model = calib.camera_model()
    P = board.corners()
    corners = [model.project(P @ R.T + t)[0] for R, t in held_poses(board, calib, 8, rng)]
    pol, _ = linear_ocam(P, corners, calib.center)
    rho = np.linspace(0.2 * h, 0.45 * h, 20)
    true = np.polynomial.polynomial.polyval(rho, calib.polynomial)
    mine = np.polynomial.polynomial.polyval(rho, pol)
    # the ray's angle at each radius
    ang = np.degrees(np.arctan2(mine, rho) - np.arctan2(true, rho))
    assert np.max(np.abs(ang)) < 0.2


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """Eight views of an 8x6 board through the helmet's 640x480 calibration, on disk."""
    calib = default_calibration("omni")
    board = Board(8, 6, 0.08)
    views = board_views(calib, board, 8, seed=3, noise_sigma=1.0)
    d = tmp_path_factory.mktemp("boards")
    paths = []
    for i, v in enumerate(views):
        p = d / f"board{i}.png"
        cv2.imwrite(str(p), v.image)
        paths.append(str(p))
    blank = d / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 90, np.uint8))
    return calib, board, views, paths, str(blank)


def test_calibrate_camera_on_rendered_boards(rendered) -> None:
    calib, board, views, paths, blank = rendered
    images = [(p, cv2.imread(p, cv2.IMREAD_GRAYSCALE)) for p in paths + [blank]]
    res = calibrate_camera(images, (8, 6), board.square)
    assert blank in [d.name for d in res.failed]
    assert len(res.used) >= 6
    found = res.calibration
    ring = found.mirror
    assert np.hypot(*np.subtract(ring.center, calib.mirror.center)) < 1.5
    assert np.hypot(*np.subtract(found.center, calib.center)) < 1.5
    assert abs(found.focal[0] / calib.focal[0] - 1) < 0.1
    # the true model on the same detected corners: its poses refined, intrinsics held
    board_pts = board_points((8, 6), board.square)
    corners = [next(d.corners for d in res.detections if d.name == n) for n in res.used]
    k = np.array([*calib.focal, *calib.center, calib.skew, calib.xi, *calib.distortion])
    true_fit = refine_omni(
        board_pts, corners, k, [res.poses[n] for n in res.used], fixed=OMNI_JACOBIAN_PARAMS
    )
    assert res.rms_all <= 1.2 * true_fit.rms_all


def test_the_command_writes_a_calibration_that_loads(rendered, tmp_path, capsys) -> None:
    from device.cli import main

    calib, board, views, paths, blank = rendered
    out = tmp_path / "helmet.toml"
    plots = tmp_path / "plots"
    plots.mkdir()
    argv = ["calib", "camera", *paths, blank, "--board", "8x6", "--square", "0.08"]
    assert main([*argv, "--out", str(out), "--plots", str(plots), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["failed"][blank] == "no 8x6 board found"
    assert set(doc["rms_per_image_px"]) <= set(paths)
    assert set(doc["std"]) == set(OMNI_JACOBIAN_PARAMS)
    # no skew in the truth: held at 0 (8 boards keep a k1 on the valley: see docs/calibrate.md)
    assert "skew" in doc["held"] and doc["calibration"]["skew"] == 0.0
    loaded = load_calibration(out)
    assert loaded.model == "omni" and loaded.mirror is not None
    assert loaded.to_dict() == doc["calibration"]
    for name in ("reprojection", "coverage"):
        img = cv2.imread(str(plots / f"{name}.png"))
        assert img is not None and img.shape == (480, 640, 3)
    assert main([*argv[:-4], "--board", "8x6", "--square", "0.08", "--model", "ocam"]) == 0
    assert "ocam camera 640x480" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--board", "8"], "--board: expected COLSxROWS"),
        (["--board", "8x2"], "at least 3x3"),
        (["--board", "8x6", "--square", "-1"], "--square -1.0"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(rendered, extra, message, capsys) -> None:
    from device.cli import main

    argv = ["calib", "camera", rendered[3][0], *extra]
    if "--square" not in extra:
        argv += ["--square", "0.08"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_too_few_boards_is_refused(rendered) -> None:
    _, board, _, paths, blank = rendered
    images = [(p, cv2.imread(p, cv2.IMREAD_GRAYSCALE)) for p in [paths[0], blank]]
    with pytest.raises(ValueError, match="at least 3 are needed"):
        calibrate_camera(images, (8, 6), board.square)


def test_pattern_and_board_points() -> None:
    assert parse_pattern("8x6") == (8, 6)
    pts = board_points((3, 2), 0.1)
    np.testing.assert_allclose(pts[:4], [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0, 0.1, 0]])
    det = find_corners(np.zeros((60, 80), np.uint8), (3, 3))
    assert not det.ok and "no 3x3 board" in det.reason


def test_small_squares_are_found_to_a_tenth_of_a_pixel() -> None:
    # the helmet's 640x480, a board 0.8-1.0 m away: squares of ~6 px, where cornerSubPix's
    # window (below the spacing) left 0.3-0.8 px per board
    calib = default_calibration("omni")
    board = Board(8, 6, 0.06)
    rng = np.random.default_rng(4)
    renderer = BoardRenderer(calib, board)
    errors = []
    for R, t in held_poses(board, calib, 3, rng, distance=(0.8, 1.0), max_tilt_deg=20.0):
        view = renderer.render(R, t, rng=rng, noise_sigma=2.0)
        det = find_corners(view.image, (8, 6), mask=calib.mirror.mask((480, 640), 2.0))
        if not det.ok:
            continue
        g = det.corners.reshape(6, 8, 2)
        # OpenCV may start from any end of the rows or columns
        best = min(
            (g, g[::-1], g[:, ::-1], g[::-1, ::-1]),
            key=lambda c: np.sum((c.reshape(-1, 2) - view.corners) ** 2),
        )
        errors.append(best.reshape(-1, 2) - view.corners)
    assert errors, "no board found"
    e = np.concatenate(errors)
    assert np.sqrt(np.mean(np.sum(e**2, axis=1))) < 0.2
